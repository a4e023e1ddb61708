"""``cmd-bench mujoco-study --timestep T``: a controller whose period is below ``T`` runs at ``T``
on both backends (``scenarios.build(..., dt=)``, the study's row builders, the report's header).

Known answers: the YAMLs' control period (1 ms) and the figure captions' bounds
(configs/baselines/figures.yaml), the requested period, the sample count ``t_end / dt + 1``.
"""

import numpy as np
import pytest

from cmd_env.model.params import CMDParams

P = CMDParams.paper()


@pytest.mark.parametrize("name,ref", [("fig5", (1.0, 1.0, 4.0)), ("fig7", (1.0, 1.0, 6.0)),
                                      ("fig11", (2.0, 2.0, 6.283185307179586))])
def test_scenario_build_dt_overrides_the_period_only(name, ref):
    from baselines import scenarios

    c1, s1 = scenarios.build(name, P)
    c2, s2 = scenarios.build(name, P, dt=0.002)
    assert c1.dt == 0.001 and c2.dt == 0.002  # the YAML's 1 ms, and the override
    assert tuple(s2["reference"]) == tuple(s1["reference"]) == ref
    if name == "fig11":  # the position law's period is its inner inertial-velocity loop's
        g1, g2 = c1.inner.gains, c2.inner.gains
        assert (g2.theta_bar_p, g2.v_bar_xf, g2.w_bar_2) == (0.6, 3.0, 15.0)  # Fig 11 caption
        assert c2.gains == c1.gains  # outer position gains untouched (no dt of their own)
    else:
        g1, g2 = c1.gains, c2.gains
        if name == "fig5":
            assert (g2.theta_bar_p, g2.w_bar_1, g2.w_bar_2) == (0.6, 2.0, 4.0)  # Fig 5 caption
        else:
            assert (g2.theta_bar_p, g2.v_bar_xf, g2.w_bar_2) == (0.4, 2.0, 4.0)  # Fig 7 caption
    assert g1.replace(dt=0.002) == g2  # nothing but dt differs
    # KEY=VALUE overrides take dt too
    assert scenarios._with_dt(["K_v=5"], 0.002) == ["K_v=5", "dt=0.002"]
    assert scenarios._with_dt(None, None) is None


def _spy(monkeypatch, fake=False):
    """Record (backend, controller period, MuJoCo timestep, sample times) of every simulate call."""
    import baselines.simulate as bs

    real, calls = bs.simulate, []

    def spy(controller, params, reference, t_end, backend="analytic", mujoco=None, **kw):
        ts = (mujoco or {}).get("timestep") if backend == "mujoco" else None
        if fake:  # a cheap stand-in: a resting robot 0.01 rad off upright
            n = int(round(t_end / controller.dt))
            p = np.zeros((n + 1, 4))
            p[:, 3] = 0.01
            r = dict(t=np.arange(n + 1) * controller.dt, p=p, v=np.zeros((n + 1, 4)), fell=False, t_fell=None,
                     roll=np.zeros(n + 1), normal_force_min=np.ones(n + 1))
        else:
            r = real(controller, params, reference, t_end, backend=backend, mujoco=mujoco, **kw)
        calls.append((backend, controller.dt, ts, r["t"]))
        return r

    monkeypatch.setattr(bs, "simulate", spy)
    return calls


def test_study_rows_at_a_2ms_timestep_run_both_backends_at_2ms(monkeypatch):
    """The real loop, 0.06 s: every controller kind (backstepping body velocity, LQR) at 2 ms on
    the analytic model and on the benchmark MuJoCo model stepped at 2 ms: 31 samples 2 ms apart."""
    from cmd_env.mujoco import fidelity
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    calls = _spy(monkeypatch)
    opts = {**BENCHMARK_MODEL, "timestep": 0.002}
    (_, rows), = fidelity.scenario_rows(P, names=("fig5",), t_end=0.06, progress=lambda m: None, options=opts)
    _, bal = fidelity.lqr_balance_row(P, t_end=0.06, options=opts)
    tr = fidelity.lqr_transient(P, (0.5, 0.0, 0.0), t_end=0.06, **opts)
    assert [(b, dt, ts) for b, dt, ts, _ in calls] == [("analytic", 0.002, None), ("mujoco", 0.002, 0.002)] * 3
    for *_, t in calls:
        assert len(t) == 31
        np.testing.assert_allclose(np.diff(t), 0.002, rtol=1e-12)
    for r in (rows, bal):
        assert [r[be]["dt"] for be in ("analytic", "mujoco")] == [0.002, 0.002]
        assert [r[be]["own_dt"] for be in ("analytic", "mujoco")] == [0.001, 0.001]
        assert not r["mujoco"]["fell"]
    assert tr["dt"] == 0.002 and not tr["fell"]


@pytest.mark.parametrize("timestep", [None, 0.001, 0.002])
def test_controllers_report_states_the_period_it_ran_at(monkeypatch, timestep):
    """Every run of the controllers table at ``max(1 ms, timestep)`` on both backends, and the
    header says so; without ``--timestep`` (or at 1 ms) the text is the checked-in one."""
    from cmd_env.mujoco import fidelity

    calls = _spy(monkeypatch, fake=True)
    opts = {} if timestep is None else {"timestep": timestep}
    text = fidelity.controllers_report(P, quick=True, progress=lambda m: None, options=opts)
    want = 0.002 if timestep == 0.002 else 0.001
    n_rows = 5 + 1 + 4 + 2  # figures, LQR balancing, random (quick), random with the YAML gains (quick)
    assert len(calls) == 2 * n_rows
    assert {(b, dt) for b, dt, *_ in calls} == {("analytic", want), ("mujoco", want)}
    if want == 0.001:
        assert "(`baselines.simulate.simulate`, controller period 1 ms); RMS" in text
    else:
        assert ("(`baselines.simulate.simulate`, controller period 2 ms = max(own period 1 ms, "
                "MuJoCo timestep 2 ms), on both backends); RMS") in text
