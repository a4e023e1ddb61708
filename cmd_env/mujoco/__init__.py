"""The MuJoCo roller model of the CMD (see docs/mujoco.md).

``MujocoCMD`` (steppable simulator with the analytic ``(p, v)`` API), ``build`` (MjSpec model
builder), ``MujocoOptions`` (contact/simulation settings), ``CMDSensors`` (typed sensor
accessors), ``set_analytic_pose`` (draw an analytic state through the visual model).
Importing this package imports mujoco (the rest of ``cmd_env`` does not).
"""

from __future__ import annotations

import os as _os

# MuJoCo picks its GL backend when it is first imported: default to headless EGL (override
# with MUJOCO_GL=osmesa or glfw before importing this package).
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    _os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])

#: why the GL backend named by MUJOCO_GL could not be loaded (None: it loaded, or was off)
GL_IMPORT_ERROR: str | None = None

try:
    import mujoco  # noqa: F401
except ImportError as exc:  # pragma: no cover
    from cmd_env.errors import MissingDependencyError

    raise MissingDependencyError("mujoco", purpose="the MuJoCo roller model") from exc
except Exception as exc:  # noqa: BLE001 - a broken GL backend (e.g. osmesa without libOSMesa)
    # Physics needs no GL: drop the half-imported Python parts and import mujoco without GL;
    # rendering then reports GL_IMPORT_ERROR (cmd_env.mujoco.render.RenderUnavailableError).
    import sys as _sys

    GL_IMPORT_ERROR = (
        f"MUJOCO_GL={_os.environ.get('MUJOCO_GL')!r} failed to load ({type(exc).__name__}: {exc})"
    )
    for _name in list(_sys.modules):
        if _name == "mujoco" or _name.startswith(("mujoco.rendering", "mujoco.osmesa",
                                                  "mujoco.egl", "mujoco.glfw", "OpenGL")):
            del _sys.modules[_name]
    _os.environ["MUJOCO_GL"] = "disable"
    import mujoco  # noqa: F401

from cmd_env.mujoco.bridge import qpos_qvel_to_state, set_analytic_pose, state_to_qpos_qvel
from cmd_env.mujoco.builder import BuiltModel, ModelIndex, MujocoOptions, TippingWarning, build
from cmd_env.mujoco.sensors import CMDSensors
from cmd_env.mujoco.sim import MujocoCMD

__all__ = [
    "BuiltModel", "CMDSensors", "ModelIndex", "MujocoCMD", "MujocoOptions", "build",
    "TippingWarning", "qpos_qvel_to_state", "set_analytic_pose", "state_to_qpos_qvel",
]
