"""Stable number formatting and provenance side files for the checked-in reports.

Checked-in reports (``results/demo.md``, ``results/paper_checks.md``,
``results/figures/figure_numbers.md``) must be byte-identical when the same code runs again, so
that re-running the README's commands leaves ``git status`` clean:

* numbers are printed to a fixed number of significant digits, and any ``|x| < ZERO_TOL``
  (1e-12, in the quantity's SI unit) prints as ``0`` -- such values are floating-point
  round-off of an exact zero (e.g. ``v_x`` of a rollout that never drives ``v_x``: -3e-18 in
  one run, +2e-19 in the next); ``-0`` prints as ``0``;
* error measures at round-off level print as ``< 1e-12`` (:func:`small`);
* no timings, dates or commit ids: those go to an untracked side file
  ``results/timings/<report>.txt`` (:func:`write_side_file`; ``results/timings/`` is in
  ``.gitignore``). A commit id in a checked-in file could never be right (committing the file
  makes a new commit) and would mark every later report ``+dirty``.
"""

from __future__ import annotations

import math
import platform
import time

#: magnitudes below this print as 0 (round-off of an exact zero)
ZERO_TOL = 1e-12


def clean(x: float, tol: float = ZERO_TOL) -> float:
    """``0.0`` for ``|x| < tol`` (and for ``-0.0``), else ``float(x)``."""
    x = float(x)
    if abs(x) < tol:
        return 0.0
    return x + 0.0


def sig(x: float, digits: int = 4, tol: float = ZERO_TOL) -> str:
    """``x`` to ``digits`` significant digits (``g`` format) after :func:`clean`."""
    x = clean(x, tol)
    if math.isnan(x) or math.isinf(x):
        return str(x)
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def sci(x: float, digits: int = 3, signed: bool = True, tol: float = ZERO_TOL) -> str:
    """``x`` in scientific notation with ``digits`` decimals (``+1.234e-03``); ``0`` below tol."""
    x = clean(x, tol)
    if x == 0:
        return "0"
    return f"{x:{'+' if signed else ''}.{digits}e}"


def small(x: float, digits: int = 2, tol: float = ZERO_TOL) -> str:
    """An error measure: ``< 1e-12`` at round-off level, else ``digits`` significant digits."""
    x = abs(float(x))
    if x < tol:
        return f"< {tol:.0e}"
    return f"{x:.{digits - 1}e}"


def complex_sig(z: complex, digits: int = 4) -> str:
    """A complex number as ``re`` or ``re+imj`` with both parts cleaned."""
    re, im = clean(z.real), clean(z.imag, 1e-9)
    return sig(re, digits) + (f"{im:+.{digits}g}j" if im != 0 else "")


def write_side_file(report_name: str, lines: list[str]) -> str:
    """Write ``results/timings/<report_name>.txt``: the commit (with ``+dirty``), the date, the
    host and ``lines`` (timings). Untracked by design; returns the path."""
    from cmd_env import results_dir
    from cmd_env.provenance import git_commit, write_atomic

    path = results_dir() / "timings" / f"{report_name}.txt"
    head = [
        f"# {report_name}: run provenance and timings (untracked; see cmd_env/reports/formatting.py)",
        f"commit: {git_commit()}",
        f"date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        f"host: {platform.node()} ({platform.machine()}, Python {platform.python_version()})",
    ]
    write_atomic(path, "\n".join(head + list(lines)) + "\n")
    return str(path)
