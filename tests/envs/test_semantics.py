"""Env semantics the evaluation harness, the MPC and the agents build on (issue #9, phase A).

* one constraint spec per env, keyed like ``info["constraint_values"]``;
* constraint values from the state derivative: the same trajectory gives the same figures at
  1 ms and 10 ms, and they equal the model's ``v_dot`` (a second implementation);
* time in seconds: one seed gives the same references at the same times at any ``dt``, and
  the episode length follows from ``episode_seconds``;
* the Position task expresses any heading target (unwrapped heading error).
"""

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401  (registers the IDs)
from cmd_env.envs.constraints import NAMES, PHI_DDOT, THETA_P, V_X_DOT, ConstraintSpec
from cmd_env.model import CMDParams, rhs

REST = dict(p=np.zeros(4), v=np.zeros(4))
TASKS = ("Balance", "BodyVelocity", "InertialVelocity", "Position", "Trajectory")


def test_constraint_spec_defaults_and_keys():
    env = gym.make("cmd_env/BodyVelocity-v0")
    spec = env.unwrapped.constraint_spec
    assert isinstance(spec, ConstraintSpec)
    # the paper's Fig. 5 bounds and the actuator limit
    assert (spec.theta_p, spec.v_x_dot, spec.phi_ddot) == (0.6, 2.0, 4.0) == (THETA_P, V_X_DOT, PHI_DDOT)
    assert spec.tau == CMDParams.preset("paper").tau_max
    assert spec.roll is None and spec.normal_force_min is None
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert list(spec.bounds()) == list(info["constraint_values"]) == list(info["violations"]) == list(NAMES[:4])
    env2 = gym.make("cmd_env/Position-v0", constraints={"theta_bar_p": 0.3, "w_bar_2": 7.0, "tau_limit": 0.5})
    b = env2.unwrapped.constraint_spec.bounds()
    assert b == {"theta_p": 0.3, "v_x_dot": 2.0, "phi_ddot": 7.0, "tau": 0.5}
    assert env2.unwrapped.constraint_spec.accel_mode == "forced"  # (position.yaml)
    with pytest.raises(Exception):
        spec.theta_p = 1.0  # frozen


def test_constraint_spec_on_the_batched_envs():
    from cmd_env.envs import make_sb3_vec_env

    venv = gym.make_vec("cmd_env/Balance-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.constraint_spec == gym.make("cmd_env/Balance-v0").unwrapped.constraint_spec
    sb3 = make_sb3_vec_env("cmd_env/Balance-v0", 2, constraints={"w_bar_1": 1.5})
    assert sb3.constraint_spec.v_x_dot == 1.5


def _torque_schedule(k):
    """Torques of 10 ms window ``k`` (4 wheels, changing every window, inside the limits): a
    large zero-sum part (no pitch reaction: turns and sideways motion) and a small common one."""
    d1, d2 = 0.6 * np.sin(0.3 * k), 0.5 * np.cos(0.2 * k)
    c = 0.03 * np.sin(0.5 * k)
    return np.array([c + d1, c - d1, c + d2, c - d2])


def _run_schedule(dt, substeps, n_windows, accel_mode="total"):
    env = gym.make("cmd_env/BodyVelocity-v0", dt=dt, substeps=substeps, fall_threshold=1.8,
                   constraints={"theta_bar_p": 1.5, "accel_mode": accel_mode}).unwrapped
    env.reset(seed=3, options=REST)
    per = int(round(0.01 / dt))
    out = []
    for k in range(n_windows):
        a = _torque_schedule(k).astype(np.float32)
        for _ in range(per):
            _, _, term, _, info = env.step(a)
            assert not term
        out.append((info["t"], dict(info["constraint_values"]), info["p"].copy(), info["v"].copy(),
                    info["tau"].copy()))
    return out


@pytest.mark.parametrize("accel_mode", ["total", "forced"])
def test_constraint_values_do_not_depend_on_the_control_period(accel_mode):
    slow = _run_schedule(0.01, 10, 25, accel_mode)   # RK4 step 1 ms in both
    fast = _run_schedule(0.001, 1, 25, accel_mode)
    params = CMDParams.preset("paper")
    for (t1, c1, p1, v1, tau1), (t2, c2, p2, v2, _) in zip(slow, fast):
        assert t1 == pytest.approx(t2, abs=1e-12)
        np.testing.assert_allclose(np.r_[p1, v1], np.r_[p2, v2], rtol=0, atol=1e-9)  # same trajectory
        for key in ("theta_p", "v_x_dot", "phi_ddot", "tau"):
            assert c1[key] == pytest.approx(c2[key], rel=1e-6, abs=1e-9), (t1, key)
        # a second implementation: the model's v_dot (numpy) at the end state and the torque
        _, vd = rhs(p1, v1, tau1, params)
        expect = vd[0] - v1[1] * v1[2] if accel_mode == "forced" else vd[0]
        assert c1["v_x_dot"] == pytest.approx(abs(expect), rel=1e-9, abs=1e-12)
        assert c1["phi_ddot"] == pytest.approx(abs(vd[2]), rel=1e-9, abs=1e-12)
    # the figures are not trivially zero
    assert max(c["v_x_dot"] for _, c, *_ in slow) > 0.5
    assert max(c["phi_ddot"] for _, c, *_ in slow) > 0.5


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_references_at_any_period(task):
    refs = {}
    for dt in (0.01, 0.001):
        env = gym.make(f"cmd_env/{task}-v0", dt=dt, substeps=1, robustness={"push": {"enabled": False}}).unwrapped
        env.reset(seed=42, options=REST)  # the upright rest state: stays there under zero torque
        per = int(round(0.01 / dt))
        out = {}
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        for k in range(1, int(round(6.0 / dt)) + 1):
            _, _, term, trunc, info = env.step(zero)
            assert not term and not trunc
            if k % per == 0:
                out[k // per] = np.r_[info["reference"], info.get("reference_velocity", [])]
        refs[dt] = out
    for k, r in refs[0.01].items():
        # piecewise-constant references: bit for bit; time functions (Trajectory): round-off of t
        np.testing.assert_allclose(refs[0.001][k], r, rtol=0, atol=1e-12, err_msg=f"t = {k * 0.01}")
    if task != "Balance":
        assert len({tuple(r) for r in refs[0.01].values()}) > 1  # the reference does change


def test_episode_length_in_seconds():
    for dt, steps in ((0.01, 1000), (0.001, 10000), (0.004, 2500)):
        env = gym.make("cmd_env/BodyVelocity-v0", dt=dt)
        assert env.unwrapped.max_episode_steps == steps
    env = gym.make("cmd_env/BodyVelocity-v0", dt=0.001, episode_seconds=0.05)
    env.reset(seed=0, options=REST)
    for k in range(1, 51):
        _, _, term, trunc, info = env.step(np.zeros(4, np.float32))
        assert not term and trunc == (k == 50)
    assert info["t"] == pytest.approx(0.05, abs=1e-15)
    assert gym.spec("cmd_env/Trajectory-v0").max_episode_steps is None  # the env truncates itself
    venv = gym.make_vec("cmd_env/Position-v0", num_envs=2, vectorization_mode="vector_entry_point", dt=0.005)
    assert venv.core.max_steps == 3000  # 15 s
    # make_vec's max_episode_steps (Gymnasium's TimeLimit) only cuts the episode shorter
    venv = gym.make_vec("cmd_env/Position-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        max_episode_steps=7)
    assert venv.core.max_steps == 7


def test_position_expresses_any_heading_target():
    from cmd_env.envs.position import PositionTask

    names = [s[0] for s in PositionTask.obs_spec]
    i_ref, i_err = 5 + names.index("phi_ref"), 5 + names.index("e_phi")
    found = False
    for seed in range(40):
        env = gym.make("cmd_env/Position-v0", task={"phi_max": 7 * np.pi})
        obs, _ = env.reset(seed=seed, options=dict(p=[0.0, 0.0, 0.5, 0.0], v=np.zeros(4)))
        _, _, _, _, info = env.step(np.zeros(4, np.float32))
        phi_r = info["reference"][2]
        if abs(phi_r) > 6 * np.pi:
            found = True
            o = env.step(np.zeros(4, np.float32))[0]
            phi = env.unwrapped.core.backend.p[0, 2]
            assert o[i_ref] == np.float32(phi_r)  # not clipped to +-4 pi
            assert o[i_err] == pytest.approx(phi_r - phi, rel=1e-6)  # unwrapped, not wrapped to +-pi
            assert abs(o[i_err]) > 5 * np.pi
            break
    assert found
    from cmd_env.errors import ParameterError

    with pytest.raises(ParameterError, match="task.phi_max"):
        gym.make("cmd_env/Position-v0", task={"phi_max": 1e3})


def test_mujoco_constraints_roll_and_lift_off():
    env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0").unwrapped
    spec = env.constraint_spec
    assert spec.roll == 0.1 and spec.normal_force_min == 0.0
    env.reset(seed=0, options=REST)
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert list(info["constraint_values"]) == list(info["violations"]) == list(spec.bounds()) == list(NAMES)
    sim = env.core.backend.sim
    weight = float(sim.model.body_mass.sum()) * 9.81
    # at rest upright on four equal wheels each carries a quarter of the weight
    assert info["constraint_values"]["lift_off"] == pytest.approx(weight / 4, rel=0.15)
    assert info["constraint_values"]["roll"] < 1e-3
    assert not info["violations"]["lift_off"] and not info["violations"]["roll"]
    # accelerations from qacc: at rest under zero torque both are ~0 (no finite-difference noise)
    assert info["constraint_values"]["v_x_dot"] < 0.2 and info["constraint_values"]["phi_ddot"] < 0.2
