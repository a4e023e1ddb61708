"""The axle-motion fix, the envelope study at a few grid points, statics of the normal forces,
the unwrapped heading, the baselines on MuJoCo, and the batched class.

Known answers: the analytic model's Rayleigh dissipation at the commanded velocity (eq 7, 8),
eq (8) kinematics, the total weight (statics), the analytic closed loop of the same controller.
"""

import dataclasses
import math

import numpy as np
import pytest

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD
from cmd_env.mujoco.batch import MujocoBatch
from cmd_env.mujoco.builder import suspension_preload
from cmd_env.mujoco.fidelity import TOL_KIN, TOL_POWER, analytic_dissipation, axial_traction_limit, steady_motion

P = CMDParams.paper()


def test_analytic_dissipation_closed_form():
    # pure v_x: every roller at v_x / (r_r sin 45deg), every wheel at |v_x| cot(45deg) / r_w
    v = 1.3
    om = v / (P.r_r * math.sin(math.pi / 4))
    th = v / P.r_w
    want = 4 * P.k_vr * om**2 + 4 * (P.k_vw + P.k_rw) * th**2
    assert analytic_dissipation((v, 0, 0), P) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("model,cmd", [("reference", (1.0, 0.0, 0.0)), ("reference", (0.0, 1.0, 0.0)),
                                       ("benchmark", (1.0, 0.0, 0.0)), ("benchmark", (0.0, 1.0, 0.0)),
                                       ("benchmark", (0.0, 0.0, 4.0))])
def test_steady_motion_along_the_axle_agrees_with_the_analytic_drag(model, cmd):
    """Issue #10's failure: at v_x = 1 m/s the old model slipped (kin 32 %, drag 0.6x); now the
    motion holds and the power that holds it is the analytic dissipation within 10 % -- in the
    jointed reference model and in the envs' benchmark model (turning on the spot: the
    reference model needs 2.4x the analytic power there, the hand-over scrub, tested in
    test_turning_drag.py; only the benchmark model is held to 10 % there)."""
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    r = steady_motion(P, cmd, **(BENCHMARK_MODEL if model == "benchmark" else {}))
    assert r.kin_error < TOL_KIN, r.measured
    assert abs(r.power_ratio - 1.0) < TOL_POWER, (r.power_mujoco, r.power_analytic)
    assert r.contact_fraction > 0.99 and r.normal_force_min > 0.5


def test_the_old_model_fails_where_the_new_one_holds():
    """Regression evidence: rigid axle, rollers with damping when out of contact, 2 ms, mu = 1."""
    old = dict(roller_spin="physical", suspension_stiffness=None, timestep=0.002, friction=1.0)
    r = steady_motion(P, (1.0, 0.0, 0.0), **old)
    assert r.kin_error > 0.1 or abs(r.power_ratio - 1.0) > 0.2


def test_wheel_normal_forces_at_rest_sum_to_the_weight():
    sim = MujocoCMD(P)
    for _ in range(200):
        sim.step(np.zeros(4))
    fn = sim.wheel_normal_forces()
    W = (P.m_p + P.n_w * P.m_w) * P.g
    assert fn.sum() == pytest.approx(W, rel=0.01)
    # equal springs on a line, pendulum CoM above B: the outer wheels carry the same, and the
    # inner ones the same (symmetric l), all within 5 % of the spring preload + wheel weight
    np.testing.assert_allclose(fn, suspension_preload(P) + P.m_w * P.g, rtol=0.05)
    assert abs(sim.roll()) < 1e-3
    assert suspension_preload(P).sum() == pytest.approx(P.m_p * P.g, rel=1e-12)
    assert suspension_preload(P) @ P.l_arr == pytest.approx(0.0, abs=1e-12)


def test_unwrapped_heading_follows_a_turn_past_pi():
    sim = MujocoCMD(P)
    sim.set_state(np.array([0, 0, 3.0, 0]), np.array([0, 0, 6.0, 0]))
    from cmd_env.mujoco.checks import hold_upright
    from cmd_env.model.kinematics import inverse_kinematics

    wf = inverse_kinematics(np.array([0, 0, 6.0]), P)
    integ = np.zeros(4)
    for _ in range(100):  # 10 ms per call, 1 s: the heading turns ~6 rad
        for _ in range(10):
            err = wf - sim.sensors.wheel_rates_absolute()
            integ += err * sim.dt
            hold_upright(sim)
            sim.step(np.clip(0.05 * err + 2.5 * integ, -1, 1))
    p_wrapped, _ = sim.get_state()
    p, v = sim.get_state(unwrap=True)
    assert p[2] > 3.0 + 5.0  # past several multiples of pi
    assert math.remainder(p[2] - p_wrapped[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert -math.pi < p_wrapped[2] <= math.pi


def test_simulate_rejects_a_bad_backend_and_period():
    from baselines.lqr import LQRController
    from baselines.simulate import simulate

    c = LQRController(P)
    with pytest.raises(ParameterError, match="backend"):
        simulate(c, P, (0, 0, 0), 0.01, backend="bullet")
    with pytest.raises(ParameterError, match="dt"):
        simulate(c, P, (0, 0, 0), 0.01, backend="mujoco", mujoco={"timestep": 0.003})


def test_lqr_balancing_on_mujoco_matches_the_analytic_closed_loop():
    """Same controller, same loop, both backends: pitch transients within 0.01 rad over 1 s."""
    from baselines.lqr import LQRController
    from baselines.simulate import simulate

    x0 = np.zeros(8)
    x0[3] = 0.1
    a = simulate(LQRController(P), P, (0, 0, 0), 1.0, x0=x0)
    m = simulate(LQRController(P), P, (0, 0, 0), 1.0, x0=x0, backend="mujoco")
    assert not m["fell"] and m["backend"] == "mujoco"
    assert np.max(np.abs(m["p"][:, 3] - a["p"][:, 3])) < 0.01
    assert m["tau"].shape == a["tau"].shape and np.all(np.abs(m["tau"]) <= P.tau_max + 1e-12)
    assert np.all(m["normal_force_min"] > 0)


def test_batch_matches_single_models_and_is_thread_count_independent():
    p0 = np.array([[0, 0, 0, 0.05], [0.1, 0, 1.0, -0.05]])
    v0 = np.array([[0.3, 0, 0, 0], [0, 0.3, 0.5, 0]])
    tau = np.array([[0.05, -0.05, 0.05, -0.05], [0.02, 0.02, -0.02, -0.02]])
    outs = []
    for nt in (1, 2):
        b = MujocoBatch(P, 2, 0.01, options={}, n_threads=nt)
        b.reset_state(np.arange(2), p0, v0)
        for _ in range(3):
            p, v = b.step(tau)
        outs.append((p, v))
        assert b.tipped().shape == (2,) and b.wheel_normal_forces().shape == (2, 4)
        b.close()
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS

    sim = MujocoCMD(P, **ENV_DEFAULT_OPTIONS)  # the batch's model: the envs' (benchmark) one
    sim.set_state(p0[1], v0[1])
    for _ in range(3):  # what the env backends do in a period: the steps, then mj_forward
        sim.step(tau[1], 10)
        sim.finish_period()
    ps, vs = sim.get_state()
    np.testing.assert_array_equal(outs[0][0][1], ps)
    np.testing.assert_array_equal(outs[0][1][1], vs)


def test_batch_rejects_bad_input():
    with pytest.raises(ParameterError, match="n_envs"):
        MujocoBatch(P, 0, 0.01)
    with pytest.raises(ParameterError, match="dt"):
        MujocoBatch(P, 1, 0.0105)
    b = MujocoBatch(P, 2, 0.01, n_threads=1)
    with pytest.raises(StateShapeError):
        b.step(np.zeros((1, 4)))
    with pytest.raises(StateShapeError):
        b.step(np.full((2, 4), np.nan))


@pytest.mark.slow
@pytest.mark.parametrize("name,t_end,ratio", [("fig5", 30.0, 2.0), ("fig6", 10.0, 2.0), ("fig7", 60.0, None),
                                          ("fig8", 10.0, None), ("fig11", 15.0, 2.0)])
def test_paper_controllers_on_mujoco_do_not_fall(name, t_end, ratio):
    """Each of the paper's controllers on a figure scenario, on MuJoCo: 0 falls, and where
    stated the tracking RMS within ``ratio`` x the analytic closed loop's. Body velocity: Figs 5
    and 6; inertial velocity: Figs 7 and 8 (no ratio: their steady errors are many times the
    analytic ones, docs/mujoco.md); position: Fig 11."""
    from baselines import scenarios
    from cmd_env.mujoco.fidelity import run_both

    _, s = scenarios.build(name, P)
    rows = run_both(lambda: scenarios.build(name, P)[0], P, s["reference"], t_end, s["controller"],
                    window=s.get("rms_window"))
    assert not rows["mujoco"]["fell"], rows
    if ratio is not None:
        assert rows["mujoco"]["rms"] <= ratio * rows["analytic"]["rms"], rows


@pytest.mark.slow
@pytest.mark.parametrize("model", ["reference", "benchmark"])
def test_envelope_grid_within_tolerance(model):
    """The whole steady grid at the default friction: power within 10 % up to 1.5 m/s (the
    benchmark model: everywhere, turning included)."""
    from cmd_env.mujoco.builder import BENCHMARK_MODEL
    from cmd_env.mujoco.fidelity import STEADY_GRID

    for label, d, speeds in STEADY_GRID:
        for s in speeds:
            cmd = np.array(d) * s
            r = steady_motion(P, cmd, **(BENCHMARK_MODEL if model == "benchmark" else {}))
            if model == "benchmark":
                assert abs(r.power_ratio - 1.0) < TOL_POWER, (label, s, r.power_ratio)
            assert r.kin_error < TOL_KIN, (label, s, r.measured)
            if r.power_analytic > 1.0 and abs(s) <= 1.5:
                assert abs(r.power_ratio - 1.0) < TOL_POWER, (label, s, r.power_ratio)


def test_fig6_does_not_tip_over_and_the_end_of_period_forward_changes_nothing():
    """Stale contacts (``roller_contacts="previous"``) tipped Fig 6 (experiment gains, axial
    acceleration 3 m/s^2) over at 0.87 s. With the contacts at the current ``qpos`` it stands,
    and the envs' end-of-period ``mj_forward`` (``finish_period``) -- what made the env loop and
    ``baselines.simulate`` differ -- no longer changes the trajectory (bit for bit)."""
    from baselines import scenarios

    runs = []
    for finish in (False, True):
        c, s = scenarios.build("fig6", P)
        sim = MujocoCMD(P)
        p, v = sim.get_state(unwrap=True)
        c.reset(np.concatenate([p, v]))
        roll = 0.0
        for i in range(1500):
            sim.step(np.asarray(c.control(np.concatenate([p, v]), tuple(s["reference"]), i * c.dt)), 1)
            if finish:
                sim.finish_period()
            p, v = sim.get_state(unwrap=True)
            roll = max(roll, abs(sim.roll()))
        runs.append((sim.data.qpos.copy(), sim.data.qvel.copy(), roll, v))
    (q0, qd0, roll0, v0), (q1, qd1, _, _) = runs
    np.testing.assert_array_equal(q0, q1)
    np.testing.assert_array_equal(qd0, qd1)
    assert roll0 < 0.02 and v0[0] > 0.5, (roll0, v0)  # upright, and tracking v_x = 1 m/s


def test_study_cli_passes_each_model_flag_to_every_run_and_refuses_a_bad_combination(tmp_path, capsys, monkeypatch):
    """``cmd-bench mujoco-study --wheel-contacts/--rollers/--cone`` set those MujocoOptions fields
    in the study's runs (the report functions receive them; the file header names them), and a
    combination MujocoOptions refuses stops before any run with one line naming the field."""
    from cmd_env import cli
    from cmd_env.mujoco import fidelity

    seen = []
    monkeypatch.setattr(fidelity, "envelope_report", lambda params, quick, progress, options: seen.append(options) or "x\n")
    assert cli.main(["mujoco-study", "--only", "envelope", "--rollers", "jointless", "--cone", "pyramidal",
                     "--wheel-contacts", "deepest", "--out", str(tmp_path)]) == 0
    assert seen == [{"wheel_contacts": "deepest", "rollers": "jointless", "cone": "pyramidal"}]
    head = (tmp_path / "envelope.md").read_text().splitlines()[0]
    assert "--wheel-contacts deepest --rollers jointless --cone pyramidal" in head, head
    assert cli.main(["mujoco-study", "--only", "envelope", "--n-rollers", "24", "--suspension-stiffness", "none",
                     "--out", str(tmp_path)]) == 0
    assert seen[-1] == {"suspension_stiffness": None, "n_rollers": 24}
    seen.pop()
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    assert cli.main(["mujoco-study", "--only", "envelope", "--preset", "benchmark", "--cone", "elliptic",
                     "--out", str(tmp_path)]) == 0
    assert seen.pop() == {**BENCHMARK_MODEL, "cone": "elliptic"}
    assert "--preset benchmark --cone elliptic" in (tmp_path / "envelope.md").read_text().splitlines()[0]
    capsys.readouterr()
    assert cli.main(["mujoco-study", "--rollers", "jointless", "--wheel-contacts", "centred",
                     "--out", str(tmp_path / "bad")]) == 1
    err = capsys.readouterr().err
    assert "rollers" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    for bad, field in ((["--n-rollers", "2"], "n_rollers"), (["--suspension-stiffness", "-5"], "suspension_stiffness")):
        assert cli.main(["mujoco-study", *bad, "--out", str(tmp_path / "bad")]) == 1
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err, err
    assert seen == [{"wheel_contacts": "deepest", "rollers": "jointless", "cone": "pyramidal"}]
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("mu", [1.0, 2.0])
def test_axial_slide_starts_at_the_closed_form_traction_limit(mu):
    """Along the axle the roller drag needs a contact force 2 k_vr v_x / (r_r^2 |sin 2 alpha|) per
    wheel (fidelity.axial_traction_limit); the roller model holds eq (8)'s kinematics below
    mu N / that (1.18 m/s per unit mu for the paper's robot) and slides above it -- the envelope's
    mu = 1 rows at 1.5-2 m/s are this physical limit, which the analytic model (infinite
    traction) does not have."""
    k = P.k_vr / P.r_r ** 2  # hand computation for the paper's robot: |f| = 2 k v_x at alpha = 45 deg
    n_load = (P.m_p + 4 * P.m_w) * P.g / 4
    v_lim = axial_traction_limit(P, mu)
    assert v_lim == pytest.approx(mu * n_load / (2 * k), rel=1e-12)
    assert v_lim == pytest.approx(1.183 * mu, rel=1e-3)
    below = steady_motion(P, (0.6 * v_lim, 0.0, 0.0), friction=mu)
    above = steady_motion(P, (1.25 * v_lim, 0.0, 0.0), friction=mu)
    assert below.kin_error < TOL_KIN and abs(below.power_ratio - 1) < TOL_POWER, below
    assert above.kin_error > 0.15 and above.power_ratio < 0.5, above


def test_axial_traction_limit_refuses_what_its_closed_form_does_not_cover():
    with pytest.raises(ParameterError, match="mu"):
        axial_traction_limit(P, 0.0)
    with pytest.raises(ParameterError, match="alpha"):
        axial_traction_limit(dataclasses.replace(P, alpha=(0.7, -0.7, 0.7, 0.7)), 1.0)


def test_the_envs_step_the_benchmark_model():
    """The MuJoCo envs' backend is BENCHMARK_MODEL (docs/mujoco.md "The benchmark model"):
    contact-emulated rollers (no roller bodies: 6 free + 4 suspension + 4 wheel dofs), 24 rollers
    per wheel, one contact per wheel, the pyramidal cone, the stiffer suspension; overridable."""
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401  (registers the envs)
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0")
    sim = env.unwrapped.core.backend.sim
    o = sim.options
    assert (o.rollers, o.wheel_contacts, o.cone, o.suspension_stiffness) == ("jointless", "deepest", "pyramidal", 50000.0)
    assert sim.index.n_rollers == BENCHMARK_MODEL["n_rollers"] == 24
    assert sim.model.nv == 6 + 4 + 4 and sim.model.nbody == 1 + 1 + 4
    env.close()
    env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0", mujoco={"rollers": "jointed", "n_rollers": 12})
    sim = env.unwrapped.core.backend.sim
    assert sim.model.nv == 6 + 4 + 4 + 4 * 12 and sim.options.wheel_contacts == "deepest"
    env.close()
    from cmd_env.mujoco.builder import MujocoOptions, reference_model

    env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0", mujoco=reference_model())  # undoes every setting
    sim = env.unwrapped.core.backend.sim
    assert sim.options == MujocoOptions(accelerometer_sensor=False) and sim.index.n_rollers == 12
    env.close()


@pytest.mark.slow
def test_the_benchmark_model_carries_the_paper_controllers_within_2x():
    """Issue #10's target on the envs' MuJoCo model: the paper's three controllers on Figs 5, 7
    and 11 and LQR balancing, 0 falls and tracking RMS within 2x the analytic model's (the
    reference model: Fig 7 11.2x; the same model with 12 rollers: 3.3x and Fig 5 falls). ~3 min."""
    from cmd_env.mujoco.builder import BENCHMARK_MODEL
    from cmd_env.mujoco.fidelity import lqr_balance_row, scenario_rows

    rows = scenario_rows(P, names=("fig5", "fig7", "fig11"), progress=lambda m: None, options=BENCHMARK_MODEL)
    rows.append(lqr_balance_row(P, options=BENCHMARK_MODEL))
    for name, r in rows:
        assert not r["mujoco"]["fell"], name
        assert r["mujoco"]["rms"] <= 2.0 * r["analytic"]["rms"], (name, r)


def test_study_quick_run_does_not_overwrite_the_checked_in_tables(monkeypatch, tmp_path):
    """``cmd-bench mujoco-study --quick`` (the README's example) writes to results/mujoco/quick/
    (ignored by git), not over the full tables in results/mujoco/."""
    from cmd_env import cli
    from cmd_env.mujoco import fidelity

    monkeypatch.setattr("cmd_env.results_dir", lambda: tmp_path)
    monkeypatch.setattr(fidelity, "envelope_report", lambda params, quick, progress, options: "quick\n")
    assert cli.main(["mujoco-study", "--quick", "--only", "envelope"]) == 0
    assert (tmp_path / "mujoco" / "quick" / "envelope.md").read_text().endswith("quick\n")
    assert not (tmp_path / "mujoco" / "envelope.md").exists()
