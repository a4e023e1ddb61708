"""Known answers for the env step: model wiring, the PFL linear response (paper Fig. 3), sign
convention, constraints, termination, truncation, robustness options and reward terms."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.model import CMDParams, rk4_step

REST = dict(init_theta_p=0.0, init_velocity=0.0)


def _make(env_id="cmd_env/Balance-v0", **kw):
    kw.setdefault("robustness", {"push": {"enabled": False}})
    return gym.make(env_id, disable_env_checker=True, **kw)


def test_torque_step_equals_model_rk4():
    env = _make("cmd_env/BodyVelocity-v0")
    obs, _ = env.reset(seed=2)
    core = env.unwrapped.core
    p0, v0 = core.backend.get_state()
    a = np.array([0.3, -0.2, 0.7, -1.0], np.float32)
    _, _, _, _, info = env.step(a)
    prm = CMDParams.paper()
    p1, v1 = rk4_step(p0[0], v0[0], a.astype(float) * prm.tau_max, prm, 0.01, 2)
    np.testing.assert_allclose(info["p"], p1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(info["v"], v1, rtol=0, atol=1e-15)
    # observation = sensors (theta_p, theta_p_dot, v_x, v_y, phi_dot) of the new state
    obs, *_ = env.step(np.zeros(4, np.float32))
    p2, v2 = core.backend.get_state()
    np.testing.assert_allclose(obs[:5], np.r_[p2[0, 3], v2[0, 3], v2[0, :3]].astype(np.float32))


def test_pfl_w_mode_realises_w_exactly_at_the_sample():
    """The w-mode input transform (eqs 51-54): with the u it computes, the model's v_dot has
    rows (v_x, phi_dot, theta_p_dot) equal to w at the state where it is computed."""
    from cmd_env.envs.core import pfl_body_inputs
    from cmd_env.model import rhs_u
    from cmd_env.pfl import pfl_u

    prm = CMDParams.paper()
    rng = np.random.default_rng(0)
    p = np.c_[rng.normal(size=(50, 3)), rng.uniform(-1.0, 1.0, 50)]
    v = rng.normal(size=(50, 4))
    w = rng.normal(size=(50, 3)) * [2, 4, 20]
    _, vd = rhs_u(p, v, pfl_body_inputs(p, v, w, prm), prm)
    np.testing.assert_allclose(vd[:, [0, 2, 3]], w, rtol=1e-9, atol=1e-9)
    # an independent solve of the same 3x3 system (model.drift_and_input + numpy.linalg.solve)
    from cmd_env.model import drift_and_input

    f, G = drift_and_input(p, v, prm)
    u2 = np.linalg.solve(G[:, [0, 2, 3], :], (w - f[:, [0, 2, 3]])[..., None])[..., 0]
    np.testing.assert_allclose(pfl_u(p, v, w, prm), u2, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("dt, rtol", [(0.01, 0.06), (0.001, 0.006)])
def test_pfl_w_mode_linear_response(dt, rtol):
    """Paper section IV / Fig. 3: under constant w the v_x, phi_dot and theta_p_dot subsystems
    respond linearly (v_x = w1 t, ...) while v_y is left to the internal dynamics. The env holds
    u over each control period (zero-order hold), so the response is linear to O(dt)."""
    big = CMDParams.paper(tau_max=1000.0)  # no saturation in this check
    env = _make(params=big, action_mode="w", dt=dt, **REST)
    env.reset(seed=0)
    w = np.array([0.5, 1.0, 0.4])
    a = (w / np.asarray(env.unwrapped.core.w_scale)).astype(np.float32)
    t_end = 0.3
    for _ in range(int(round(t_end / dt))):
        _, _, term, _, info = env.step(a)
        assert not term and not info["tau_saturated"]
    v = info["v"]
    np.testing.assert_allclose([v[0], v[2], v[3]], w * t_end, rtol=rtol)
    assert abs(v[1]) > 1e-3  # v_y is not linearised


def test_sign_convention_through_the_env():
    """theta_p > 0 leans towards -b_y: with free wheels (tau = 0) it falls further and the base
    recoils towards +b_y; holding the lean (w = 0 in PFL mode) needs v_y_dot < 0 (eq 78)."""
    env = _make()
    env.reset(seed=0, options={"p": [0, 0, 0, 0.1], "v": [0, 0, 0, 0]})
    for _ in range(5):
        obs, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["v"][1] > 0 and obs[3] > 0 and info["p"][3] > 0.1
    env = _make(action_mode="w")
    env.reset(seed=0, options={"p": [0, 0, 0, 0.1], "v": [0, 0, 0, 0]})
    for _ in range(5):
        obs, _, _, _, info = env.step(np.zeros(3, np.float32))
    assert info["v"][1] < 0 and obs[3] < 0
    assert info["p"][3] == pytest.approx(0.1, abs=1e-4)  # held (to the O(dt) zero-order hold error)


def test_constraint_values_and_violations():
    env = _make(constraints={"theta_bar_p": 0.2, "w_bar_1": 0.5, "w_bar_2": 1.0})
    env.reset(seed=0, options={"p": [0, 0, 0, 0.15], "v": [0, 0, 0, 0]})
    from cmd_env.model import rhs

    params = env.unwrapped.core.params
    seen = set()
    for _ in range(60):
        _, _, term, _, info = env.step(np.array([1.0, 1.0, -1.0, -1.0], np.float32))
        cv, vi = info["constraint_values"], info["violations"]
        assert cv["theta_p"] == pytest.approx(abs(info["p"][3]))
        # the model's state derivative at the end of the step, under the applied torque
        _, vd = rhs(info["p"], info["v"], info["tau"], params)
        assert cv["v_x_dot"] == pytest.approx(abs(vd[0]))
        assert cv["phi_ddot"] == pytest.approx(abs(vd[2]))
        assert vi["theta_p"] == (cv["theta_p"] > 0.2)
        assert vi["v_x_dot"] == (cv["v_x_dot"] > 0.5)
        assert vi["phi_ddot"] == (cv["phi_ddot"] > 1.0)
        assert info["cost"] == sum(vi.values())
        seen |= {k for k, x in vi.items() if x}
        if term:
            break
    assert {"theta_p", "v_x_dot", "phi_ddot"} <= seen


def test_forced_acceleration_mode():
    env = _make(constraints={"accel_mode": "forced"})
    env.reset(seed=0, options={"p": [0, 0, 0, 0], "v": [0.3, 0.4, 2.0, 0]})
    from cmd_env.model import rhs

    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    v1 = info["v"]
    _, vd = rhs(info["p"], v1, info["tau"], env.unwrapped.core.params)
    forced = vd[0] - v1[1] * v1[2]  # eq 94: v_x_dot - v_y phi_dot
    assert abs(forced - vd[0]) > 0.1  # (the two modes differ here)
    assert info["constraint_values"]["v_x_dot"] == pytest.approx(abs(forced))


def test_fall_terminates_at_threshold():
    env = _make(fall_threshold=1.0)
    env.reset(seed=0, options={"p": [0, 0, 0, 0.3], "v": [0, 0, 0, 0]})
    prev = 0.3
    for k in range(300):
        obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))
        if term:
            break
        prev = info["p"][3]
    assert term and info["fell"] and not info["diverged"] and not trunc
    assert abs(info["p"][3]) > 1.0 >= abs(prev)
    assert info["reward_terms"]["fall"] == -10.0


def test_divergence_flag_never_nan():
    env = _make(constraints={"tau_limit": 1e7}, params={"preset": "paper", "tau_max": 1e7})
    obs0, _ = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.ones(4, np.float32))
    assert term and info["diverged"] and not info["fell"]
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    assert np.array_equal(obs, obs0)  # the last finite observation
    assert obs in env.observation_space


def test_time_limit_truncates():
    env = gym.make("cmd_env/Balance-v0", max_episode_steps=5, robustness={"push": {"enabled": False}}, **REST)
    env.reset(seed=0)
    flags = [env.step(np.zeros(4, np.float32))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]
    # the envs truncate themselves after episode_seconds (task yaml): 10 s and 20 s
    assert gym.spec("cmd_env/Balance-v0").max_episode_steps is None
    assert gym.make("cmd_env/Balance-v0").unwrapped.max_episode_steps == 1000
    assert gym.make("cmd_env/Trajectory-v0").unwrapped.max_episode_steps == 2000


def test_actuator_delay():
    env = _make(robustness={"action_delay": 0.02, "push": {"enabled": False}})
    env.reset(seed=0)
    cmds = [np.full(4, x, np.float32) for x in (0.1, 0.2, 0.3, 0.4, 0.5)]
    applied = [env.step(c)[4]["tau"] for c in cmds]
    np.testing.assert_allclose(applied[0], 0)
    np.testing.assert_allclose(applied[1], 0)
    for k in range(2, 5):
        np.testing.assert_allclose(applied[k], cmds[k - 2].astype(float) * 1.0)


@pytest.mark.parametrize("dt", [0.01, 0.001])
def test_action_delay_is_in_seconds(dt):
    # 20 ms of delay: 2 periods at 10 ms, 20 at 1 ms -- a torque step commanded at t = 0 acts
    # from t = 20 ms on at either period (the torque over the step ending at t is applied at t - dt)
    env = _make(dt=dt, robustness={"action_delay": 0.02, "push": {"enabled": False}})
    env.reset(seed=0)
    assert env.unwrapped.core.delay_steps == round(0.02 / dt)
    t_on = None
    for k in range(int(round(0.05 / dt))):
        info = env.step(np.full(4, 0.3, np.float32))[4]
        if t_on is None and info["tau"][0] != 0.0:
            t_on = info["t"] - dt  # the start of the first period with the torque applied
    assert t_on == pytest.approx(0.02, abs=1e-9)


def test_action_delay_rounds_to_whole_periods():
    # the delay line works in periods: a delay between two multiples of dt is rounded to the nearest
    for delay, periods in ((0.004, 0), (0.006, 1), (0.016, 2), (0.024, 2)):
        assert _make(robustness={"action_delay": delay}).unwrapped.core.delay_steps == periods, delay


def test_actuator_first_order_lag():
    T = 0.05
    env = _make(robustness={"actuator_lag": T, "push": {"enabled": False}})
    env.reset(seed=0)
    for k in range(1, 11):
        tau = env.step(np.full(4, 0.5, np.float32))[4]["tau"]
        np.testing.assert_allclose(tau, 0.5 * (1 - math.exp(-k * 0.01 / T)), rtol=1e-12)


def test_pushes_at_scheduled_times():
    kw = dict(**REST)
    env = _make(robustness={"push": {"enabled": True, "interval": [0.5, 0.5], "dv_max": [0.2, 0.3, 0.4]}}, **kw)
    twin = _make(robustness={"push": {"enabled": False}}, **kw)
    env.reset(seed=5)
    twin.reset(seed=5)
    pushes = []
    for k in range(120):
        a = np.zeros(4, np.float32)
        i1 = env.step(a)[4]
        i2 = twin.step(a)[4]
        if np.any(i1["push"] != 0):
            pushes.append(k)
            assert np.all(np.abs(i1["push"]) <= [0.2, 0.3, 0.4])
        if k < 50:
            assert np.array_equal(i1["v"], i2["v"])
    assert pushes == [50, 100]
    assert not np.array_equal(i1["v"], i2["v"])


def test_sensor_noise_and_bias_statistics():
    n = 4000
    venv = gym.make_vec("cmd_env/Balance-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        robustness={"sensor_noise": {"theta_p": 0.01, "v_x": 0.02},
                                    "sensor_bias": {"phi_dot": 0.05}, "push": {"enabled": False}})
    venv.reset(seed=0)
    z = np.zeros((n, 4), np.float32)
    obs1, _, _, _, info1 = venv.step(z)
    obs2, _, _, _, info2 = venv.step(z)
    e_th = obs1[:, 0] - info1["p"][:, 3]
    e_vx = obs1[:, 2] - info1["v"][:, 0]
    assert np.std(e_th) == pytest.approx(0.01, rel=0.05) and abs(np.mean(e_th)) < 4 * 0.01 / np.sqrt(n)
    assert np.std(e_vx) == pytest.approx(0.02, rel=0.05)
    b1 = obs1[:, 4] - info1["v"][:, 2]
    b2 = obs2[:, 4] - info2["v"][:, 2]
    np.testing.assert_allclose(b1, b2, atol=1e-6)  # a bias is constant within an episode
    assert np.std(b1) == pytest.approx(0.05, rel=0.05)
    np.testing.assert_allclose(obs1[:, 1], info1["v"][:, 3], atol=1e-6)  # channel without noise
    # noise is independent between steps
    e2 = obs2[:, 0] - info2["p"][:, 3]
    assert abs(np.corrcoef(e_th, e2)[0, 1]) < 0.06


def test_parameter_randomisation_ranges():
    env = _make(robustness={"param_randomization": {"m_p": 0.2, "I_p": 0.1}, "roller_friction_scale": [0.5, 2.0],
                            "push": {"enabled": False}})
    base = CMDParams.paper()
    seen = []
    for ep in range(20):
        env.reset(seed=0 if ep == 0 else None)
        prm = env.unwrapped.core.backend.params_of(0)
        assert 0.8 * base.m_p <= prm.m_p <= 1.2 * base.m_p
        assert all(0.9 * b <= x <= 1.1 * b for x, b in zip(prm.I_p, base.I_p))
        assert 0.5 * base.k_vr <= prm.k_vr <= 2.0 * base.k_vr
        assert prm.h == base.h and prm.r_w == base.r_w
        seen.append(prm.m_p)
    assert len(set(seen)) == 20
    # the randomised model is the one integrated: a heavier robot accelerates less under torque
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.ones(4, np.float32))
    prm = env.unwrapped.core.backend.params_of(0)
    p1, v1 = rk4_step(np.zeros(4) + env.unwrapped.core.backend.p[0] * 0, np.zeros(4), np.ones(4), prm, 0.01, 2)
    env2 = _make(params=prm, **REST)
    env2.reset(seed=0, options={"p": [0, 0, 0, 0], "v": [0, 0, 0, 0]})
    env.reset(seed=3, options={"p": [0, 0, 0, 0], "v": [0, 0, 0, 0]})
    prm3 = env.unwrapped.core.backend.params_of(0)
    _, _, _, _, ia = env.step(np.ones(4, np.float32))
    env2 = _make(params=prm3, **REST)
    env2.reset(seed=0, options={"p": [0, 0, 0, 0], "v": [0, 0, 0, 0]})
    _, _, _, _, ib = env2.step(np.ones(4, np.float32))
    np.testing.assert_allclose(ia["v"], ib["v"], rtol=1e-12, atol=1e-15)


def test_reward_terms_sum_and_formulas():
    env = _make("cmd_env/BodyVelocity-v0", reward={"w_alive": 0.1, "w_effort": 0.2, "w_constraint": 0.3})
    env.reset(seed=1)
    for _ in range(20):
        _, r, term, _, info = env.step(np.array([0.5, -0.5, 0.2, 0.9], np.float32))
        t = info["reward_terms"]
        assert r == pytest.approx(sum(t.values()))
        err = info["tracking_error"]
        assert t["tracking"] == pytest.approx(math.exp(-np.sum((err / np.array([0.2, 0.2, 0.5])) ** 2)))
        assert t["effort"] == pytest.approx(-0.2 * np.mean(info["tau"] ** 2))
        cv = info["constraint_values"]
        bounds = {"theta_p": 0.6, "v_x_dot": 2.0, "phi_ddot": 4.0, "tau": 1.0}
        pen = sum(min(1.0, max(0.0, cv[k] / b - 1)) for k, b in bounds.items()) / 4  # the mean
        assert t["constraint"] == pytest.approx(-0.3 * pen)
        assert t["alive"] == 0.1
        np.testing.assert_allclose(err, info["reference"] - info["v"][:3])
        if term:
            break


def test_same_task_code_on_both_backends():
    for task in ("Balance", "Trajectory"):
        ea = _make(f"cmd_env/{task}-v0")
        em = _make(f"cmd_env/{task}-v0", backend="mujoco")
        assert ea.observation_space == em.observation_space and ea.action_space == em.action_space
        assert type(ea.unwrapped.core.task) is type(em.unwrapped.core.task)
        oa, _ = ea.reset(seed=4)
        om, _ = em.reset(seed=4)
        np.testing.assert_allclose(oa, om, atol=1e-6)
        rng = np.random.default_rng(0)
        for _ in range(30):
            a = rng.uniform(-0.2, 0.2, 4).astype(np.float32)
            ra, rm = ea.step(a), em.step(a)
        # rollers in contact vs the rolling model: close over 0.3 s open loop
        np.testing.assert_allclose(ra[0][:5], rm[0][:5], atol=0.15)
        assert set(ra[4]) == set(rm[4])


def test_reset_state_option_validated():
    from cmd_env.errors import ParameterError, StateShapeError

    env = _make()
    with pytest.raises(StateShapeError, match="options\\['p'\\]"):
        env.reset(seed=0, options={"p": [0, 0, 0]})
    with pytest.raises(ParameterError):
        env.reset(seed=0, options={"state": [0, 0, 0, 0]})


def test_default_substeps_error_against_a_fine_reference():
    """Default dt = 10 ms with 2 RK4 substeps: against 64 substeps the state error after 1 s of
    random torques (spinning up to 10 rad/s, over 0.6 s) stays below 1e-4, and halving the step cuts the
    error by ~16 (RK4 is 4th order) -- the justification of the default in docs/envs.md."""
    rng = np.random.default_rng(0)
    n = 64
    acts = rng.uniform(-0.3, 0.3, (60, n, 4)).astype(np.float32)
    v0 = np.zeros((n, 4))
    v0[:, 2] = rng.uniform(-10, 10, n)
    finals = {}
    for sub in (1, 2, 64):
        venv = gym.make_vec("cmd_env/Balance-v0", num_envs=n, vectorization_mode="vector_entry_point",
                            substeps=sub, fall_threshold=1.8,
                            robustness={"push": {"enabled": False}})
        venv.reset(seed=0)
        core = venv.unwrapped.core
        core.backend.set_state(np.arange(n), np.zeros((n, 4)), v0)
        alive = np.ones(n, bool)
        for k in range(60):
            _, _, term, _, _ = venv.step(acts[k])
            alive &= ~term
        finals[sub] = (core.backend.p.copy(), core.backend.v.copy(), alive)
    ok = finals[1][2] & finals[2][2] & finals[64][2]
    assert ok.sum() > 10
    err = {s: np.abs(np.c_[finals[s][0], finals[s][1]] - np.c_[finals[64][0], finals[64][1]])[ok].max() for s in (1, 2)}
    assert err[2] < 1e-4
    assert 8 < err[1] / err[2] < 32


def test_mujoco_backend_parameter_randomisation_rebuilds_the_model():
    env = _make("cmd_env/Balance-MuJoCo-v0", robustness={"param_randomization": {"m_p": 0.2}, "push": {"enabled": False}})
    env.reset(seed=0)
    be = env.unwrapped.core.backend
    m1, sim1 = be.params_of(0).m_p, be.sim
    env.reset()
    m2, sim2 = be.params_of(0).m_p, be.sim
    assert m1 != m2 and sim1 is not sim2
    assert sim2.params.m_p == m2
    obs, r, *_ = env.step(np.zeros(4, np.float32))
    assert np.all(np.isfinite(obs))


def test_privileged_observation_is_the_true_state():
    env = _make("cmd_env/Position-v0", privileged=True, robustness={"sensor_noise": {"theta_p": 0.05, "v_x": 0.05},
                                                                     "push": {"enabled": False}})
    plain = _make("cmd_env/Position-v0")
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 9
    env.reset(seed=0)
    obs, *_, info = env.step(env.action_space.sample())
    p, v = info["p"], info["v"]
    want = np.array([p[0], p[1], np.sin(p[2]), np.cos(p[2]), p[3], v[0], v[1], v[2], v[3]], np.float32)
    np.testing.assert_allclose(obs[-9:], want, rtol=1e-6, atol=1e-7)
    assert abs(obs[0] - p[3]) > 1e-4  # while the sensor channel is noisy


def test_mujoco_blow_up_is_reported_as_divergence():
    """MuJoCo resets its data after a numerical blow-up; the backend reports that as
    divergence instead of a silently teleported state."""
    env = _make("cmd_env/Balance-MuJoCo-v0", constraints={"tau_limit": 1e6},
                params={"preset": "paper", "tau_max": 1e6})
    obs0, _ = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.ones(4, np.float32))
    assert term and info["diverged"] and np.array_equal(obs, obs0) and np.isfinite(r)


def test_mujoco_step_after_a_blow_up_starts_from_the_reset_data():
    """After the blow-up MuJoCo has reset its data: a further step (as a vector env's autoreset
    does before resetting) starts from that state, so its constraint values are finite."""
    env = _make("cmd_env/Balance-MuJoCo-v0", constraints={"tau_limit": 1e6},
                params={"preset": "paper", "tau_max": 1e6})
    env.reset(seed=0)
    _, _, term, _, info = env.step(np.ones(4, np.float32))
    assert term and info["diverged"]
    _, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert np.isfinite(r) and all(np.isfinite(v) for v in info["constraint_values"].values())
