"""LQR known answers, the Policy protocol (SB3 compatibility, residual-zero), gain configs."""

import math

import gymnasium as gym
import numpy as np
import pytest

from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
from baselines.config import GAINS, BodyVelocityGains, load_gains
from baselines.lqr import LQRController, lqr_cost, reduced_linearisation
from baselines.policy import ControllerPolicy, Policy
from baselines.simulate import simulate
from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model import CMDParams, rhs_u, rk4_step

PAR = CMDParams.paper()


def test_lqr_cost_equals_x0_P_x0():
    c = LQRController(PAR)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x0 = rng.normal(size=5) * np.array([0.1, 0.5, 0.5, 1.0, 0.5])
        J = lqr_cost(c.A_r, c.B_r, c.K, c.Q, c.R, x0, t_end=40.0)
        assert J == pytest.approx(x0 @ c.P @ x0, rel=1e-7)


def test_lqr_closed_loop_stable_and_riccati():
    c = LQRController(PAR)
    Acl = c.A_r - c.B_r @ c.K
    assert np.max(np.linalg.eigvals(Acl).real) < 0
    # continuous algebraic Riccati equation residual
    res = c.A_r.T @ c.P + c.P @ c.A_r - c.P @ c.B_r @ np.linalg.solve(c.R, c.B_r.T) @ c.P + c.Q
    assert np.max(np.abs(res)) < 1e-8 * np.max(np.abs(c.P))



def test_reduced_linearisation_equals_finite_difference_jacobian():
    """Known answer from a second route: central differences of the nonlinear model
    (cmd_env.model.rhs_u) at upright rest, on (theta_p, v_x, v_y, phi_dot, theta_p_dot)."""
    A_r, B_r = reduced_linearisation(PAR)
    idx = (3, 4, 5, 6, 7)

    def xdot(x, u):
        pd, vd = rhs_u(x[:4], x[4:], u, PAR)
        return np.concatenate([pd, vd])[list(idx)]

    h = 1e-6
    A_fd = np.empty((5, 5))
    for j, k in enumerate(idx):
        e = np.zeros(8)
        e[k] = h
        A_fd[:, j] = (xdot(e, np.zeros(3)) - xdot(-e, np.zeros(3))) / (2 * h)
    B_fd = np.empty((5, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        B_fd[:, j] = (xdot(np.zeros(8), e) - xdot(np.zeros(8), -e)) / (2 * h)
    np.testing.assert_allclose(A_r, A_fd, atol=1e-6 * max(1.0, np.max(np.abs(A_fd))))
    np.testing.assert_allclose(B_r, B_fd, atol=1e-6 * max(1.0, np.max(np.abs(B_fd))))


def test_lqr_bad_state_is_state_shape_error():
    c = LQRController(PAR)
    with pytest.raises(StateShapeError):
        c.control(np.zeros(7))
    with pytest.raises(StateShapeError):
        c.control(np.full(8, np.nan))


@pytest.mark.parametrize("ref", [(0.5, 0.5, 1.0), (1.0, 1.0, 4.0)])
def test_lqr_tracks_body_velocity_on_nonlinear_model(ref):
    c = LQRController(PAR, reference=ref)
    r = simulate(c, PAR, ref, 8.0)
    np.testing.assert_allclose(r["v"][-1, :3], ref, atol=2e-3)
    assert r["p"][-1, 3] == pytest.approx(c.xi_ref[0], abs=2e-3)


def test_lqr_linear_feedforward_misses_coupling():
    """The linear steady state ignores v_x phi_dot: a documented steady-state error."""
    ref = (0.5, 0.5, 1.0)
    c = LQRController(PAR, reference=ref, feedforward="linear")
    r = simulate(c, PAR, ref, 5.0)
    assert abs(r["v"][-1, 1] - 0.5) > 0.1


def _controllers():
    return [
        BodyVelocityController(PAR, BodyVelocityGains(theta_bar_p=0.6, w_bar_1=2, w_bar_2=4), (1.0, 1.0, 4.0)),
        InertialVelocityController(PAR, None, (1.0, 1.0, 6.0)),
        PositionController(PAR, None, None, (2.0, 2.0, 2 * math.pi)),
        LQRController(PAR, reference=(0.5, 0.5, 1.0)),
    ]


@pytest.mark.parametrize("idx", range(4))
def test_policy_gives_same_torques_as_direct_calls(idx):
    """Residual-zero property: driving a controller through predict() changes nothing."""
    import copy

    ctrl = _controllers()[idx]
    direct = copy.deepcopy(ctrl)
    pol = ControllerPolicy(ctrl, obs_layout="state")
    assert isinstance(pol, Policy)
    p, v = np.zeros(4), np.zeros(4)
    direct.reset(np.zeros(8))
    for i in range(300):
        x = np.concatenate([p, v])
        a_pol, st = pol.predict(x)
        a_dir = np.asarray(direct.control(x, None, i * direct.dt))
        assert st is None
        np.testing.assert_array_equal(a_pol, a_dir)
        p, v = rk4_step(p, v, a_dir, PAR, direct.dt)
    # normalised actions are tau / tau_max
    pol2 = ControllerPolicy(copy.deepcopy(_controllers()[idx]), obs_layout="state", action="normalized")
    a = pol2.predict(np.zeros(8))[0]
    d = copy.deepcopy(_controllers()[idx])
    d.reset(np.zeros(8))
    np.testing.assert_allclose(a * PAR.tau_max, d.control(np.zeros(8)), rtol=0, atol=0)


class _StateEnv(gym.Env):
    """Minimal analytic-model env with the state observation layout (fixture for SB3)."""

    metadata = {"render_modes": []}

    def __init__(self, dt=0.001, steps=1500):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (8,), np.float64)
        self.action_space = gym.spaces.Box(-10.0, 10.0, (PAR.n_w,), np.float64)
        self.dt, self.steps = dt, steps

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.p, self.v, self.k = np.zeros(4), np.zeros(4), 0
        return np.concatenate([self.p, self.v]), {}

    def step(self, action):
        self.p, self.v = rk4_step(self.p, self.v, np.asarray(action, float), PAR, self.dt)
        self.k += 1
        reward = -float((self.v[1] - 0.5) ** 2)
        fell = abs(self.p[3]) > 1.2
        return np.concatenate([self.p, self.v]), reward, fell, self.k >= self.steps, {}


def test_sb3_evaluate_policy_accepts_baselines():
    """SB3's evaluate_policy runs a baseline unchanged and scores it exactly as a direct
    closed-loop simulation does."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = make_vec_env(_StateEnv, n_envs=2, seed=0)
    gains = BodyVelocityGains(theta_bar_p=0.6, w_bar_1=2, w_bar_2=4)
    ref = (0.0, 0.5, 0.0)
    pol = ControllerPolicy(BodyVelocityController(PAR, gains, ref), obs_layout="state")
    rewards, lengths = evaluate_policy(pol, venv, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and all(n == 1500 for n in lengths)
    assert len(pol._copies) == 2
    r = simulate(BodyVelocityController(PAR, gains, ref), PAR, ref, 1.5)
    expected = -np.sum((r["v"][1:, 1] - 0.5) ** 2)
    np.testing.assert_allclose(rewards, expected, rtol=1e-6)
    assert abs(r["v"][-1, 1] - 0.5) < 0.05


def test_policy_batched_episode_start_resets():
    ctrl = BodyVelocityController(PAR, None, (0.0, 0.3, 0.0))
    pol = ControllerPolicy(ctrl, obs_layout="state")
    obs = np.zeros((3, 8))
    a1, _ = pol.predict(obs, episode_start=np.ones(3, bool))
    a2, _ = pol.predict(obs, episode_start=np.zeros(3, bool))
    a3, _ = pol.predict(obs, episode_start=np.ones(3, bool))
    assert a1.shape == (3, 4)
    np.testing.assert_array_equal(a1, a3)
    assert not np.array_equal(a1, a2)  # internal states advanced
    # reference from the observation
    pol_r = ControllerPolicy(BodyVelocityController(PAR, None), obs_layout="state")
    act, _ = pol_r.predict(np.r_[np.zeros(8), 0.0, 0.3, 0.0])
    np.testing.assert_array_equal(act, a1[0])
    with pytest.raises(ParameterError):
        ControllerPolicy(BodyVelocityController(PAR, None), obs_layout="state").predict(np.zeros(8))


def test_yaml_defaults_equal_dataclasses_and_overrides():
    for name, cls in GAINS.items():
        assert load_gains(name) == cls()
    g = load_gains("body_velocity", ["K_v=5", "theta_bar_p=0.6"])
    assert g.K_v == 5.0 and g.theta_bar_p == 0.6
    with pytest.raises(ParameterError) as ei:
        load_gains("body_velocity", ["K_vv=5"])
    assert "K_v" in str(ei.value)
    with pytest.raises(ParameterError):
        load_gains("body_velocty")
    with pytest.raises(ParameterError):
        load_gains("body_velocity", ["theta_bar_p=2.0"])
