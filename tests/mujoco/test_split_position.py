"""The compiled period's split position stage (``MujocoCMD.split_position``,
``cmd_env.mujoco._fast``): ``mj_fwdPosition``'s parts called one by one so that the jointless
model's constraints are built once, after its contact edit, instead of twice.

Known answers: ``mj_fwdPosition`` itself (``split_position=False``, the whole stage and the
rebuild after the edit) and the Python loop (``compiled_period=False``), bit for bit -- state,
accelerations, contact and applied forces, warm start -- over periods with landings, a fall
and the pair filter's redo; and the load-time check, which must reject a split that leaves a
part out or calls two out of order.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.mujoco import MujocoCMD, _fast
from cmd_env.mujoco.builder import BENCHMARK_MODEL
from cmd_env.mujoco.pair_filter import S_REDO, S_STEPS

P = CMDParams.paper()
FIELDS = ("qpos", "qvel", "qacc", "xfrc_applied", "qacc_warmstart", "qfrc_constraint", "actuator_force")


def test_split_is_used_on_the_mujoco_it_was_read_from():
    """The split's parts are MuJoCo 4.1.0's: there it must pass its load check and be on for
    the envs' model; on any other version it is off, with the reason."""
    sim = MujocoCMD(P, **BENCHMARK_MODEL)
    if mujoco.__version__ == _fast._SPLIT_VERSION:
        assert _fast.SPLIT_POSITION and _fast._SPLIT_WHY is None and sim.split_position
    else:
        assert not _fast.SPLIT_POSITION and "MuJoCo" in _fast._SPLIT_WHY and not sim.split_position
        with pytest.raises(ParameterError, match="split_position"):
            sim.split_position = True


def test_load_check_rejects_a_wrong_split():
    """The check compares the split stage + the rest of ``mj_step`` with ``mj_step`` on a probe:
    leaving out ``mj_transmission`` (stale actuator moments) or building the islands before the
    constraints must fail it."""
    if not _fast.SPLIT_POSITION:
        pytest.skip(f"no split position stage here: {_fast._SPLIT_WHY}")
    assert _fast._split_position_api() is None
    assert "differs" in _fast._split_position_api(after=_fast._SPLIT_AFTER[:3])
    assert "differs" in _fast._split_position_api(
        after=("mj_island", "mj_makeConstraint", "mj_projectConstraint", "mj_transmission"))


@pytest.mark.parametrize("case", ["rolling", "drop", "fall", "redo"])
def test_split_stage_is_mj_fwdPosition_bit_for_bit(case):
    """Split (``a``), whole ``mj_fwdPosition`` + rebuild (``b``) and the Python loop (``c``) give
    the same data after every period. ``drop``: 5 mm up, so contacts appear mid-period and at a
    finish (the compiled call returns early and Python finishes the step); ``fall``: 3 N m
    torques tip the robot over (body contacts); ``redo``: the pair filter's kinematics made wrong
    (wheel angles 0.3 rad off), so that it drops touching rollers and must redo the collision --
    in the split stage only the collision is redone (its other parts depend on ``qpos`` alone)."""
    if not _fast.SPLIT_POSITION:
        pytest.skip(f"no split position stage here: {_fast._SPLIT_WHY}")
    a, b, c = (MujocoCMD(P, **BENCHMARK_MODEL, **kw) for kw in ({}, {}, {"compiled_period": False}))
    b.split_position = False
    if case == "redo":
        for s in (a, b):
            s._pf[10][:, 10] += 0.3
    assert a.split_position and not b.split_position and a._compiled and b._compiled and not c._compiled
    for s in (a, b, c):
        s.set_state(np.zeros(4), np.array([0.4, 0.6, 1.5, 0.0]))
        if case == "drop":
            s.data.qpos[s.index.root_qpos + 2] += 0.005
            mujoco.mj_forward(s.model, s.data)
            s._cview = None
    rng = np.random.default_rng(11)
    assert a._pf[0][0] == 1  # (the pair filter is on)
    ncon = set()
    for k in range(40):
        tau = rng.uniform(-0.4, 0.4, P.n_w) if case != "fall" else np.full(P.n_w, 3.0) * (-1) ** (k // 20)
        n = 1 if (case == "drop" and k < 30) else 10
        for s in (a, b, c):
            s.data.ctrl[s.index.actuators] = tau
            s.advance(n, finish=True)
        for f in FIELDS:
            for s in (b, c):
                np.testing.assert_array_equal(getattr(a.data, f), getattr(s.data, f), err_msg=f"{f} step {k}")
        for s in (b, c):
            assert a.data.ncon == s.data.ncon and a.data.nefc == s.data.nefc
            np.testing.assert_array_equal(a.data.efc_force[:a.data.nefc], s.data.efc_force[:s.data.nefc])
        np.testing.assert_array_equal(a.wheel_normal_forces(), c.wheel_normal_forces())
        ncon.add(a.data.ncon)
    if case == "drop":
        assert 0 in ncon and max(ncon) >= P.n_w
    if case == "fall":
        assert a.tipped() or abs(a.get_state()[0][3]) > 1.0  # (it fell)
    assert (a._pf[-1][S_REDO] > 0) == (case == "redo")


def test_next_period_reuses_the_finish_position_stage_only_while_it_is_the_datas():
    """The first physics step of a period skips its position stage when the previous period's
    finish left it (the same ``qpos``: a function of ``qpos`` alone) -- counted by the pair
    filter (10 position stages per 10-step period instead of 11) -- and redoes it after anything
    else wrote the data: ``forward()`` (a reset, a push), a plain ``mj_forward`` (MuJoCo's own,
    unedited contacts and frames at the same ``qpos``), a changed ``qpos``. In every case the
    period equals one whose position stage is recomputed (``b``: the saved finish cleared)."""
    a, b = (MujocoCMD(P, **BENCHMARK_MODEL) for _ in range(2))
    for s in (a, b):
        s.set_state(np.zeros(4), np.array([0.3, 0.5, 1.0, 0.0]))
    rows = [tuple(np.zeros((1, k)) for k in (4, 4, 4, 2)) for _ in range(2)]
    rng = np.random.default_rng(5)
    stages, touched = [], []
    for k in range(24):
        tau = rng.uniform(-0.3, 0.3, P.n_w)
        what = k % 4 if k > 0 else 2
        if what == 1:  # a plain mj_forward on a (not through MujocoCMD)
            mujoco.mj_forward(a.model, a.data)
        elif what == 2:  # forward() on both (what a reset or a push ends with)
            a.forward()
            b.forward()
        elif what == 3:  # qpos moved by 1e-9 on both, nothing else
            for s in (a, b):
                s.data.qpos[s.index.root_qpos] += 1e-9
        touched.append(what != 0)
        b._ru[0][0] = 0  # (b recomputes every period's first position stage)
        s0 = a._pf[-1][S_STEPS]
        a.period(tau, 10, 0, *rows[0])
        b.period(tau, 10, 0, *rows[1])
        stages.append(int(a._pf[-1][S_STEPS] - s0))
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(a.data, f), getattr(b.data, f), err_msg=f"{f} period {k}")
        np.testing.assert_array_equal(a.data.efc_force[:a.data.nefc], b.data.efc_force[:b.data.nefc])
        for x, y in zip(*rows):
            np.testing.assert_array_equal(x, y)
    assert a.data.ncon > 0  # (on its wheels: the reuse check compared contact frames)
    # 10 position stages (reused) after an untouched period, 11 (recomputed) after any write
    assert stages == [11 if t else 10 for t in touched]
