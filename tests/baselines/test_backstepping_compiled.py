"""The compiled laws (cmd_env.pfl.scalar, newton_theta_ss, the barrier substeps) reproduce the
pure-Python laws they replaced: the paper scenarios bit for bit against traces recorded on main
ca1c467 (tests/data/backstepping_pre_compile.npz; the pre-change code is the second route)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from baselines.scenarios import run_scenario

DATA = np.load(Path(__file__).resolve().parents[1] / "data" / "backstepping_pre_compile.npz")
TRACES = ("p", "v", "tau", "theta_pr", "w1", "w2")


def _check(name):
    r, _, _ = run_scenario(name)
    for k in TRACES:
        x = np.asarray(r[k])
        np.testing.assert_array_equal(x[::500], DATA[f"{name}/{k}"], err_msg=f"{name}/{k}")
        np.testing.assert_array_equal(x[-1:], DATA[f"{name}/{k}@last"], err_msg=f"{name}/{k} (last)")


@pytest.mark.parametrize("name", ["fig6", "fig8"])  # body, inertial velocity: 20 k steps
def test_compiled_laws_reproduce_the_python_laws(name):
    _check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig5", "fig7", "fig11", "fig12"])
def test_compiled_laws_reproduce_the_python_laws_long(name):
    _check(name)


def test_the_laws_are_compiled():
    from cmd_env.model import _fast
    from cmd_env.pfl import scalar

    if not _fast.AVAILABLE:
        pytest.skip("numba disabled (CMD_BENCH_NO_NUMBA): the same functions run interpreted")
    from numba.core.dispatcher import Dispatcher

    from baselines import backstepping
    from cmd_env.analysis import steady_state

    for f in (scalar.f_vy_real, scalar.f_vy_complex, scalar.u_real, steady_state._newton,
              backstepping._barrier_euler, backstepping._rate_law, backstepping._law_tail):
        assert isinstance(f, Dispatcher), f
