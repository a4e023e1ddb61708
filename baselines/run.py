"""Run a baseline controller on the analytic model from the command line.

    cmd-bench baseline body_velocity --reference 1 1 4 --set theta_bar_p=0.6 --t-end 10
    cmd-bench baseline --scenario fig7

Gains: ``configs/baselines/<controller>.yaml``, overridden by ``--set KEY=VALUE`` (repeatable).
Prints the final state and the controller diagnostics; ``--out`` saves the trajectories as
``.npz``: ``--out run.npz`` writes that file, ``--out DIR`` (an existing directory, or a path
ending in ``/``) writes ``DIR/<controller or scenario>.npz``; any other suffix is an error.

Bounds (checked before anything is simulated): ``--reference`` finite; ``--t-end`` finite in
``(0, T_END_MAX]`` = (0, 600] s -- the simulation is a Python loop over control periods
(~50 us each) that keeps every step in memory, so 600 s at 1 ms is 6e5 steps, about a minute
and ~100 MB. Runs longer than a few seconds print progress on stderr.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from cmd_env.cli import ArgumentParser

#: the longest simulated time ``--t-end`` accepts [s] (module docstring)
T_END_MAX = 600.0


def _finite(text: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(val):
        raise argparse.ArgumentTypeError(f"{text!r}: allowed finite numbers")
    return val


def _t_end(text: str) -> float:
    val = _finite(text)
    if not 0 < val <= T_END_MAX:
        raise argparse.ArgumentTypeError(
            f"{text!r}: allowed 0 < t_end <= {T_END_MAX:g} s (simulated time)")
    return val


def out_path(out: str, name: str) -> Path:
    """Where ``--out OUT`` writes: OUT itself if it ends in ``.npz``, ``OUT/<name>.npz`` if OUT
    is an existing directory or ends with a path separator; otherwise ParameterError."""
    from cmd_env.errors import ParameterError

    p = Path(out)
    if p.is_dir() or out.endswith(("/", "\\")):
        return p / f"{name}.npz"
    if p.suffix != ".npz":
        raise ParameterError("--out", out, "a path ending in .npz, or a directory")
    return p


def _progress_reference(ref, t_end: float):
    """``reference_fn`` for :func:`baselines.simulate.simulate` that reports progress."""
    from cmd_env.cli import Progress

    prog = {"bar": None}

    def fn(t):
        bar = prog["bar"]
        if bar is None:
            bar = prog["bar"] = Progress("baseline: simulated", t_end, unit="s", every=3.0)
        bar.update(t)
        return ref

    return fn, prog


def main(argv=None) -> int:
    from baselines.config import GAINS

    ap = ArgumentParser(prog="cmd-bench baseline", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("controller", nargs="?", choices=sorted(GAINS), help="controller (or use --scenario)")
    ap.add_argument("--scenario", help="a figure scenario of configs/baselines/figures.yaml (fig5, fig7, ...)")
    ap.add_argument("--reference", nargs=3, type=_finite, metavar=("R1", "R2", "R3"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="gain override")
    ap.add_argument("--set-velocity", action="append", default=[], metavar="KEY=VALUE",
                    help="inertial-velocity gain override (position controller)")
    ap.add_argument("--preset", default="paper", choices=["paper", "prototype"])
    ap.add_argument("--t-end", type=_t_end, default=10.0,
                    help=f"simulated time [s], 0 < t_end <= {T_END_MAX:g} (default 10)")
    ap.add_argument("--out", help="save trajectories: FILE.npz, or a directory (writes DIR/<name>.npz)")
    a = ap.parse_args(argv)
    if a.scenario is None and (a.controller is None or a.reference is None):
        ap.error("give a controller and --reference, or --scenario")
    name = a.scenario or a.controller
    out = out_path(a.out, name) if a.out else None  # a bad --out fails before the run

    from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
    from baselines.config import load_gains
    from baselines.lqr import LQRController
    from baselines.simulate import simulate
    from cmd_env.model import CMDParams

    if a.scenario:
        from baselines.scenarios import run_scenario

        print(f"baseline: running scenario {a.scenario} ...", file=sys.stderr, flush=True)
        r, m, s = run_scenario(a.scenario)
        print(json.dumps({k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in m.items()},
                         indent=2, default=str))
    else:
        par = CMDParams.preset(a.preset)
        ref = tuple(a.reference)
        if a.controller == "body_velocity":
            c = BodyVelocityController(par, load_gains("body_velocity", a.set), ref)
        elif a.controller == "inertial_velocity":
            c = InertialVelocityController(par, load_gains("inertial_velocity", a.set), ref)
        elif a.controller == "position":
            c = PositionController(par, load_gains("position", a.set), load_gains("inertial_velocity", a.set_velocity), ref)
        else:
            c = LQRController(par, load_gains("lqr", a.set), ref)
        ref_fn, prog = _progress_reference(ref, a.t_end)
        r = simulate(c, par, ref, a.t_end, reference_fn=ref_fn)
        if prog["bar"] is not None:
            prog["bar"].close()
        print("final p:", np.array2string(r["p"][-1], precision=5))
        print("final v:", np.array2string(r["v"][-1], precision=5))
        print("diagnostics:", r["diagnostics"])
    if out is not None:
        from cmd_env.provenance import write_atomic

        buf = io.BytesIO()
        np.savez(buf, **{k: v for k, v in r.items() if isinstance(v, np.ndarray)})
        write_atomic(out, buf.getvalue())
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
