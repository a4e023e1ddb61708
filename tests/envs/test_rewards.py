"""Rewards that teach: under every task's default reward, falling is never better than staying up.

The failure this reproduces (issue #9): with ``w_alive = 0`` and a summed constraint penalty, a
step with exploration noise cost up to 2.05 while a fall cost 10 once, so PPO learned to fall.
Now every step before termination earns ``r >= w_alive - w_effort - w_constraint >= 0``.
"""

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.envs.config import make_config

TASKS = ("Balance", "BodyVelocity", "InertialVelocity", "Position", "Trajectory")
YAML = {"Balance": "balance", "BodyVelocity": "body_velocity", "InertialVelocity": "inertial_velocity",
        "Position": "position", "Trajectory": "trajectory"}


def _fall_return(env_id):
    """Return of an immediate fall: full torque on every wheel from the start."""
    env = gym.make(env_id)
    env.reset(seed=1)
    total, steps = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(np.ones(env.action_space.shape, dtype=np.float32))
        total += r
        steps += 1
        if term or trunc:
            break
    assert term and info["fell"] and steps < 100, (steps, info)
    return total


def _hold_return(env_id):
    """Return of holding still upright with the LQR baseline (reference: rest), full episode."""
    from baselines.lqr import LQRController

    env = gym.make(env_id)
    core = env.unwrapped.core
    lqr = LQRController(core.params, reference=(0.0, 0.0, 0.0))
    env.reset(seed=1)
    p, v = core.backend.get_state()
    total, steps = 0.0, 0
    while True:
        tau = np.asarray(lqr.control(np.r_[p[0], v[0]]))
        _, r, term, trunc, info = env.step((tau / core.tau_max).astype(np.float32))
        total += r
        steps += 1
        p, v = info["p"][None], info["v"][None]
        if term or trunc:
            break
    assert trunc and not term and steps == env.unwrapped.max_episode_steps
    return total


@pytest.mark.parametrize("task", TASKS)
def test_falling_is_worse_than_holding_still(task):
    env_id = f"cmd_env/{task}-v0"
    fall, hold = _fall_return(env_id), _hold_return(env_id)
    assert fall < hold


@pytest.mark.parametrize("task", TASKS)
def test_every_step_before_termination_earns_at_least_zero(task):
    cfg = make_config(YAML[task], {})
    rw = cfg.reward
    assert rw.w_alive >= rw.w_effort + rw.w_constraint  # the documented condition
    # random actions violate the rate constraints nearly every step (the PPO failure mode)
    env = gym.make(f"cmd_env/{task}-v0")
    env.reset(seed=5)
    env.action_space.seed(5)
    n_viol, rewards = 0, []
    for _ in range(300):
        _, r, term, trunc, info = env.step(env.action_space.sample())
        if term or trunc:
            assert info["reward_terms"]["fall"] == (-rw.w_fall if term else 0.0)
            env.reset()
            continue
        n_viol += info["cost"] > 0
        rewards.append(r)
        terms = info["reward_terms"]
        assert r == pytest.approx(sum(terms.values()), abs=1e-12)
        assert -rw.w_constraint <= terms["constraint"] <= 0 and -rw.w_effort <= terms["effort"] <= 0
    assert n_viol > 50
    assert min(rewards) >= 0.0


@pytest.mark.parametrize("form", ["gauss", "l1"])
def test_the_tracking_term_is_the_documented_function_of_the_tracking_error(form):
    """``track_form``: the reported tracking term against its closed form, recomputed here from
    the step's own ``info["tracking_error"]`` and the configured scales."""
    scales = np.array([2.0, 2.0, 4.0])
    env = gym.make("cmd_env/Position-v0", reward={"track_scale": list(scales), "track_form": form, "w_track": 2.0})
    env.reset(seed=3)
    env.action_space.seed(3)
    vals = []
    for _ in range(200):
        _, _, term, trunc, info = env.step(0.3 * env.action_space.sample())
        d = np.abs(np.asarray(info["tracking_error"]) / scales)
        expect = 2.0 * (np.exp(-np.sum(d * d)) if form == "gauss" else 1.0 / (1.0 + np.sum(d)))
        assert info["reward_terms"]["tracking"] == pytest.approx(expect, rel=1e-12, abs=1e-15)
        vals.append(expect)
        if term or trunc:
            env.reset()
    assert np.ptp(vals) > 0.05  # the errors changed: the comparison covers a range of the term


def test_an_unknown_tracking_form_is_refused_by_name():
    from cmd_env.errors import ParameterError

    with pytest.raises(ParameterError, match=r"reward\.track_form"):
        gym.make("cmd_env/Position-v0", reward={"track_form": "huber"})
