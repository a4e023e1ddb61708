"""Test-suite wide settings. Keep this light: no heavy imports here.

Tests use pytest's importlib import mode (see pyproject.toml): test directories need no
``__init__.py``, and shared helpers belong in fixtures here or in a directory's conftest.py.
"""

import os

# Headless MuJoCo rendering unless the caller chose a backend (e.g. MUJOCO_GL=osmesa).
os.environ.setdefault("MUJOCO_GL", "egl")
