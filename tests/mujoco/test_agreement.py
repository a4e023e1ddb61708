"""MuJoCo roller model vs the analytic model (cmd_env.model), in the regime where both agree.

Known answers: eq (8) for the kinematics; the analytic model's f_vy_ss for the steady lean;
the analytic model's trajectories for short open-loop segments (Brax-style).
"""

import numpy as np
import pytest

from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD
from cmd_env.mujoco.checks import (
    KINEMATIC_CASES,
    LQRController,
    closed_loop,
    f_vy_ss,
    lean_for,
    open_loop_segments,
    run_wheel_rates,
    steady_lean,
)

P = CMDParams.paper()


@pytest.mark.parametrize("case", list(KINEMATIC_CASES))
def test_kinematics_body_velocity_matches_eq8_within_3_percent(case):
    """Wheels servoed to eq (8)'s rates (robot held upright): body velocity within 3 %."""
    sim = MujocoCMD(P, n_rollers=12)
    r = run_wheel_rates(sim, KINEMATIC_CASES[case])
    assert r.servo_error < 0.005, "the wheel-rate servo itself must track (else the test is moot)"
    assert r.rel_error < 0.03, (r.command, r.measured)
    assert np.all(np.isfinite(r.vel))


@pytest.mark.slow
@pytest.mark.parametrize("n_rollers", [8, 20])
@pytest.mark.parametrize("preset", ["paper", "prototype"])
def test_kinematics_other_roller_counts_and_presets(n_rollers, preset):
    prm = CMDParams.preset(preset)
    for case, cmd in KINEMATIC_CASES.items():
        r = run_wheel_rates(MujocoCMD(prm, n_rollers=n_rollers), cmd)
        assert r.rel_error < 0.03, (case, r.command, r.measured)


def test_f_vy_ss_matches_the_paper_sign_and_gravity_term():
    # zero lean, at rest: no acceleration; positive lean accelerates v_y negatively (eq 78)
    assert abs(f_vy_ss(0.0, 0.0, 0.0, 0.0, P)) < 1e-12
    assert f_vy_ss(0.05, 0.0, 0.0, 0.0, P) < 0
    # small-angle slope of eq (78) with w = 0: -g/(1 + i) with the paper's i = 0.54
    slope = f_vy_ss(1e-4, 0, 0, 0, P) / 1e-4
    assert slope == pytest.approx(-9.81 / 1.54, rel=0.02)
    th = lean_for(0.5, 0, 0, 0, P)
    assert f_vy_ss(th, 0, 0, 0, P) == pytest.approx(0.5, abs=1e-9)
    assert f_vy_ss(lean_for(-1.0, 0.3, 0.1, 1.5, P), 0.3, 0.1, 1.5, P) == pytest.approx(-1.0, abs=1e-9)


def test_analytic_roller_power_is_k_vr_times_eq7_rates_squared():
    """The model's roller dissipation (friction_matrix, other dampings off) equals the paper's
    sum k_vr Omega_i^2 with eq (7)'s Omega_i (roller_rates) -- two routes to one number."""
    from cmd_env.model.kinematics import roller_rates
    from cmd_env.mujoco.checks import analytic_roller_power

    for v in ([0.2, 0, 0, 0], [0.1, -0.3, 0.7, 0.4], [-0.5, 0.2, -1.0, 0.0]):
        om = roller_rates(np.array(v[:3]), P)
        assert analytic_roller_power(v, P) == pytest.approx(P.k_vr * float(om @ om), rel=1e-12)
    assert analytic_roller_power([0.2, 0, 0, 0], P.replace(k_vr=0.0)) == 0.0


def test_f_vy_ss_from_the_model_equals_the_analysis_package():
    from cmd_env.analysis import steady_state as ss
    from cmd_env.mujoco.checks import f_vy_ss_from_model

    for args in [(0.1, 0.0, 0.0, 0.0), (-0.2, 0.3, 0.5, 1.5), (0.05, -0.5, -1.0, 2.0)]:
        assert f_vy_ss_from_model(*args, P) == pytest.approx(float(ss.f_vy_ss(*args, P)), rel=1e-9, abs=1e-12)


def test_same_lqr_stabilises_both_backends_from_the_same_tilt():
    ctrl = LQRController(P)
    p0, v0 = np.array([0.0, 0.0, 0.0, 0.05]), np.zeros(4)
    res = {}
    for name, be in (("mujoco", MujocoCMD(P)), ("analytic", "analytic")):
        t, Pp, V, T = closed_loop(be, ctrl, p0, v0, 3.0, params=P)
        res[name] = (t, Pp, V)
        late = t > 2.0
        assert np.max(np.abs(Pp[late, 3])) < 0.01, name  # upright
        assert np.max(np.abs(V[late])) < 0.05, name  # at rest
        assert np.max(np.abs(Pp[:, 3])) < 0.06, name  # never fell further
    # and the recovery transients agree (first second, while the motion is large)
    tm, Pm, _ = res["mujoco"]
    ta, Pa, _ = res["analytic"]
    early = tm < 1.0
    assert np.max(np.abs(Pm[early, 3] - Pa[early, 3])) < 0.01


LEAN_CASES = {
    "accelerate_+0.5": dict(a_y=0.5),
    "accelerate_-1.0": dict(a_y=-1.0),
    "turn_0.3_1.5": dict(v_x=0.3, phi_dot=1.5),
    "turn_-0.5_2.0": dict(v_x=-0.5, phi_dot=2.0),
}


@pytest.mark.parametrize("case", list(LEAN_CASES))
def test_steady_lean_matches_f_vy_ss_within_10_percent(case):
    r = steady_lean(MujocoCMD(P), case, t_end=3.0, t_window=1.0, **LEAN_CASES[case])
    assert abs(r.theta_f_vy_ss) > 0.02, "the case must need a real lean to be a test"
    assert r.rel_error < 0.10, r


def test_open_loop_segments_agree_within_tolerance():
    """Held torques |tau| <= 0.1 N m (below the traction limit) for 0.1 s from sampled states."""
    res = open_loop_segments(MujocoCMD(P), n_segments=8, t_seg=0.1, tau_scale=0.1, seed=0)
    # phi_dot: the worst of the 8 segments (the strafing yaw response, docs/mujoco.md) is 0.158 rad/s
    # with roller_contacts="current" (0.143 with the stale "previous" contacts); median 0.035
    tol = np.array([3e-3, 3e-3, 8e-3, 5e-3, 0.05, 0.05, 0.17, 0.15])
    for r in res:
        assert np.all(r["max_abs_diff"] < tol), (r["max_abs_diff"], r["p0"], r["v0"])


def test_open_loop_disagreement_beyond_the_traction_limit_is_detected():
    """With torques above mu * N r_w the rollers slip, which the analytic model cannot do:
    the check must see it (it would be a check that cannot fail otherwise)."""
    res = open_loop_segments(MujocoCMD(P), n_segments=4, t_seg=0.1, tau_scale=0.6, seed=0)
    worst = np.max([r["max_abs_diff"] for r in res], axis=0)
    assert worst[7] > 0.1 or worst[6] > 0.1
