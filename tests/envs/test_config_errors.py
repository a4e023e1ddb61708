"""Invalid kwargs and actions give typed errors naming the argument; saturation is documented."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401  (registers the IDs)
from cmd_env.errors import ParameterError, StateShapeError


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"bakend": "analytic"}, "bakend"),
        ({"backend": "bullet"}, "backend"),
        ({"action_mode": "torques"}, "action_mode"),
        ({"dt": -0.01}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": 1.5}, "substeps"),
        ({"fall_threshold": 3.0}, "fall_threshold"),
        ({"constraints": {"theta_bar_p": -0.1}}, "constraints.theta_bar_p"),
        ({"constraints": {"theta_bar_p": 1.3}}, "constraints.theta_bar_p"),
        ({"constraints": {"w_bar_1": 0.0}}, "constraints.w_bar_1"),
        ({"constraints": {"wbar_2": 1.0}}, "constraints.wbar_2"),
        ({"reward": {"w_effort": -1.0}}, "reward.w_effort"),
        ({"reward": {"track_scale": [0.1, 0.0, 0.1]}}, "reward.track_scale[1]"),
        ({"reward": {"track_scale": [0.1, 0.1]}}, "reward.track_scale"),
        ({"robustness": {"param_randomization": {"mass": 0.1}}}, "robustness.param_randomization.mass"),
        ({"robustness": {"param_randomization": {"m_p": 1.5}}}, "robustness.param_randomization.m_p"),
        ({"robustness": {"sensor_noise": {"pitch": 0.1}}}, "robustness.sensor_noise.pitch"),
        ({"robustness": {"action_delay": -1}}, "robustness.action_delay"),
        ({"robustness": {"push": {"interval": [3.0, 1.0]}}}, "robustness.push.interval"),
        ({"task": {"ref_max": [1.0, 1.0]}}, "task.ref_max"),
        ({"task": {"segment_length": [1.0, 2.0]}}, "task.segment_length"),
        ({"w_scale": [1.0, 1.0, 0.0]}, "w_scale[2]"),
        ({"params": "protoype"}, "params"),
    ],
)
def test_invalid_kwargs_raise_parameter_error_naming_the_field(kwargs, field):
    with pytest.raises(ParameterError) as exc:
        gym.make("cmd_env/BodyVelocity-v0", **kwargs)
    assert exc.value.field == field
    assert isinstance(exc.value, ValueError)


def test_unknown_key_suggests_closest():
    with pytest.raises(ParameterError, match="did you mean 'backend'"):
        gym.make("cmd_env/Balance-v0", bakend="mujoco")
    with pytest.raises(ParameterError, match="did you mean 'sensor_noise'"):
        gym.make("cmd_env/Balance-v0", robustness={"sensor_nose": {}})


def test_trajectory_options_validated():
    with pytest.raises(ParameterError, match="did you mean 'circle'"):
        gym.make("cmd_env/Trajectory-v0", task={"paths": ["circel"]})
    with pytest.raises(ParameterError) as exc:
        gym.make("cmd_env/Trajectory-v0", task={"ranges": {"gap": [[0.2, 0.3], [10, 12], [3.0, 4.0]]}})
    assert exc.value.field == "task.ranges.gap[2]"


def test_vector_env_kwargs_validated():
    with pytest.raises(ParameterError) as exc:
        gym.make_vec("cmd_env/Balance-v0", num_envs=4, vectorization_mode="vector_entry_point", backend="bullet")
    assert exc.value.field == "backend"
    with pytest.raises(ParameterError) as exc:
        gym.make_vec("cmd_env/Balance-v0", num_envs=4, vectorization_mode="vector_entry_point", autoreset_mode="always")
    assert exc.value.field == "autoreset_mode"


@pytest.mark.parametrize("mode, dim", [("torque", 4), ("u", 3), ("w", 3)])
def test_wrong_action_shape_and_nan_raise(mode, dim):
    env = gym.make("cmd_env/BodyVelocity-v0", action_mode=mode, disable_env_checker=True)
    env.reset(seed=0)
    assert env.action_space.shape == (dim,)
    with pytest.raises(StateShapeError, match="action must have shape"):
        env.step(np.zeros(dim + 1, np.float32))
    with pytest.raises(StateShapeError, match="action must have shape"):
        env.step(np.zeros((2, dim), np.float32))
    a = np.zeros(dim, np.float32)
    a[1] = np.nan
    with pytest.raises(StateShapeError, match="NaN or inf.*index \\(0, 1\\)"):
        env.step(a)
    a[1] = np.inf
    with pytest.raises(StateShapeError, match="NaN or inf"):
        env.step(a)
    with pytest.raises(StateShapeError, match="real array"):
        env.step(np.array(["a"] * dim))


def test_vector_wrong_action_shape():
    venv = gym.make_vec("cmd_env/Balance-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(StateShapeError, match=r"shape \(3, 4\)"):
        venv.step(np.zeros((3, 3), np.float32))


def test_out_of_box_action_is_clipped_to_the_box():
    """Actions outside [-1, 1] are clipped (documented): same result as the clipped action."""
    results = []
    for a in (np.array([3.0, -7.0, 0.5, 1.0], np.float32), np.array([1.0, -1.0, 0.5, 1.0], np.float32)):
        env = gym.make("cmd_env/Balance-v0", disable_env_checker=True)
        env.reset(seed=1)
        obs, r, *_, info = env.step(a)
        results.append((obs, r, info))
    assert np.array_equal(results[0][0], results[1][0]) and results[0][1] == results[1][1]
    assert results[0][2]["action_clipped"] and not results[1][2]["action_clipped"]


def test_in_range_but_saturated_u_action_is_clipped_per_wheel():
    """u at a corner of its box is in the action space but needs |tau_i| > tau_max: the torques
    are clipped per wheel to +-tau_max, reported as saturation and a torque violation."""
    env = gym.make("cmd_env/Balance-v0", action_mode="u", disable_env_checker=True)
    env.reset(seed=0)
    core = env.unwrapped.core
    prm = core.params
    a = np.array([1.0, 1.0, 1.0], np.float32)
    tau_dem = prm.Lambda_pinv @ (a * core.u_scale)
    assert np.max(np.abs(tau_dem)) > prm.tau_max  # the premise: demand beyond the limit
    _, _, _, _, info = env.step(a)
    assert not info["action_clipped"]
    assert info["tau_saturated"]
    np.testing.assert_allclose(info["tau_demanded"], tau_dem, rtol=1e-12)
    np.testing.assert_allclose(info["tau"], np.clip(tau_dem, -prm.tau_max, prm.tau_max), rtol=1e-12)
    assert info["violations"]["tau"] and info["constraint_values"]["tau"] == pytest.approx(np.max(np.abs(tau_dem)))
    # a small u is realised exactly: no saturation, applied = demanded
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.05, -0.05, 0.05], np.float32))
    assert not info["tau_saturated"] and not info["violations"]["tau"]
    np.testing.assert_allclose(info["tau"], info["tau_demanded"])
    u_back = prm.Lambda @ info["tau"]
    np.testing.assert_allclose(u_back, np.array([0.05, -0.05, 0.05]) * core.u_scale, atol=1e-6)


def test_u_scale_default_is_the_largest_realisable_body_input():
    env = gym.make("cmd_env/Balance-v0", action_mode="u", disable_env_checker=True)
    core = env.unwrapped.core
    lam, tmax = core.params.Lambda, core.params.tau_max
    # known answer: |u_j| <= tau_max * sum_i |Lambda_ji|, attained at tau = tau_max sign(Lambda_j)
    for j in range(3):
        tau = tmax * np.sign(lam[j])
        assert (lam @ tau)[j] == pytest.approx(core.u_scale[j])


# ---- review findings (typed errors; backends must agree on the torque limit)
def test_tau_limit_above_the_actuator_limit_is_rejected():
    import gymnasium as gym

    with pytest.raises(ParameterError, match="constraints.tau_limit"):
        gym.make("cmd_env/Balance-v0", constraints={"tau_limit": 2.0})


def test_params_field_typo_names_the_field_and_suggests():
    import gymnasium as gym

    with pytest.raises(ParameterError, match=r"params\.mp.*'m_p'"):
        gym.make("cmd_env/Balance-v0", params={"preset": "paper", "mp": 1.0})


@pytest.mark.parametrize("kw", [{"privileged": "yes"}, {"substeps": True}])
def test_bools_and_strings_are_not_silently_coerced(kw):
    import gymnasium as gym

    with pytest.raises(ParameterError, match=list(kw)[0]):
        gym.make("cmd_env/Balance-v0", **kw)


def test_batched_action_shape_on_single_env_raises():
    import gymnasium as gym
    import numpy as np

    from cmd_env.errors import StateShapeError

    env = gym.make("cmd_env/Balance-v0")
    env.reset(seed=0)
    with pytest.raises(StateShapeError, match="action"):
        env.step(np.zeros((1, 4), dtype=np.float32))


def test_non_integer_num_envs_raises():
    import gymnasium as gym

    with pytest.raises(ParameterError, match="num_envs"):
        gym.make_vec("cmd_env/Balance-v0", num_envs=2.5, vectorization_mode="vector_entry_point")
