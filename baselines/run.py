"""Run a baseline controller on the analytic model from the command line.

    cmd-bench baseline body_velocity --reference 1 1 4 --set theta_bar_p=0.6 --t-end 10
    cmd-bench baseline --scenario fig7

Gains: ``configs/baselines/<controller>.yaml``, overridden by ``--set KEY=VALUE`` (repeatable).
Prints the final state and the controller diagnostics; ``--out FILE.npz`` saves trajectories.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np


def main(argv=None) -> int:
    from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
    from baselines.config import GAINS, load_gains
    from baselines.lqr import LQRController
    from baselines.simulate import simulate
    from cmd_env.model import CMDParams

    ap = argparse.ArgumentParser(prog="cmd-bench baseline", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("controller", nargs="?", choices=sorted(GAINS), help="controller (or use --scenario)")
    ap.add_argument("--scenario", help="a figure scenario of configs/baselines/figures.yaml (fig5, fig7, ...)")
    ap.add_argument("--reference", nargs=3, type=float, metavar=("R1", "R2", "R3"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="gain override")
    ap.add_argument("--set-velocity", action="append", default=[], metavar="KEY=VALUE",
                    help="inertial-velocity gain override (position controller)")
    ap.add_argument("--preset", default="paper", choices=["paper", "prototype"])
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--out", help="save trajectories to this .npz file")
    a = ap.parse_args(argv)
    if a.scenario:
        from baselines.scenarios import run_scenario

        r, m, s = run_scenario(a.scenario)
        print(json.dumps({k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in m.items()},
                         indent=2, default=str))
    else:
        if a.controller is None or a.reference is None:
            ap.error("give a controller and --reference, or --scenario")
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
        r = simulate(c, par, ref, a.t_end)
        print("final p:", np.array2string(r["p"][-1], precision=5))
        print("final v:", np.array2string(r["v"][-1], precision=5))
        print("diagnostics:", r["diagnostics"])
    if a.out:
        np.savez(a.out, **{k: v for k, v in r.items() if isinstance(v, np.ndarray)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
