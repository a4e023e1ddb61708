"""Write tests/data/backstepping_pre_compile.npz: the paper scenarios (configs/baselines/figures.yaml)
simulated by the backstepping controllers of the checkout on ``PYTHONPATH``, every 500th sample of
the traces ``p v tau theta_pr w1 w2`` (key ``<scenario>/<trace>``) and the last one (``...@last``).

Recorded on main ca1c467 (pure-Python laws, before they were compiled):
``cd /tmp && PYTHONPATH=<main checkout> python <worktree>/tests/data/backstepping_pre_compile.py OUT``.
"""

import sys

import numpy as np

from baselines.scenarios import load_scenarios, run_scenario

TRACES = ("p", "v", "tau", "theta_pr", "w1", "w2")


def record() -> dict:
    out = {}
    for name in sorted(load_scenarios()):
        r, _, _ = run_scenario(name)
        for k in TRACES:
            x = np.asarray(r[k])
            out[f"{name}/{k}"] = x[::500].copy()
            out[f"{name}/{k}@last"] = x[-1:].copy()
    return out


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], **record())
