"""Lagrangian constraint handling: r' = r - lambda c exactly, and the dual update's direction."""

from __future__ import annotations

import numpy as np
import pytest

from agents.lagrangian import CostPenaltyVecEnv, LagrangianCallback, dual_update
from agents.vec import make_base_venv

ENV_ID = "cmd_env/BodyVelocity-v0"


def test_dual_update_closed_form():
    assert dual_update(1.0, [3.0, 5.0], budget=2.0, lr=0.1) == pytest.approx(1.2)   # cost > budget: up
    assert dual_update(1.0, [0.0, 1.0], budget=2.0, lr=0.1) == pytest.approx(0.85)  # below: down
    assert dual_update(0.05, [0.0], budget=2.0, lr=0.1) == 0.0                      # projected at 0
    assert dual_update(0.7, [], budget=2.0, lr=0.1) == 0.7                          # no episode
    assert dual_update(0.2, [30.0], budget=2.0, lr=0.1, lam_max=0.25) == 0.25       # capped (3.0 uncapped)
    assert dual_update(0.2, [0.0], budget=2.0, lr=0.1, lam_max=0.25) == 0.0         # the cap leaves 0 alone


def test_penalised_reward_is_r_minus_lambda_c():
    """Second route: the same seeded env without the wrapper, same actions."""
    lam, n = 0.7, 4
    env = CostPenaltyVecEnv(make_base_venv(ENV_ID, n, seed=5), lam=lam)
    ref = make_base_venv(ENV_ID, n, seed=5)
    env.reset()
    ref.reset()
    rng = np.random.default_rng(0)
    total_cost, ep_cost, ended = 0.0, np.zeros(n), []
    for _ in range(300):
        a = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        _, r_pen, done, infos = env.step(a)
        _, r, done_ref, infos_ref = ref.step(a)
        c = np.array([d["cost"] for d in infos_ref])
        np.testing.assert_array_equal(r_pen, (r.astype(np.float64) - lam * c).astype(np.float32))
        np.testing.assert_array_equal([d["reward_task"] for d in infos], r)
        np.testing.assert_array_equal(done, done_ref)
        total_cost += c.sum()
        ep_cost += c
        for i in np.nonzero(done_ref)[0]:
            ended.append(ep_cost[i])
            assert infos[i]["episode_cost"] == ep_cost[i]
            ep_cost[i] = 0.0
    assert total_cost > 0 and ended  # random torques violate the constraints; episodes ended
    assert env.completed_costs == ended


@pytest.mark.parametrize("budget, lam0, direction", [(0.0, 0.0, "up"), (1e6, 2.0, "down")])
def test_multiplier_moves_with_a_real_learner(tmp_path, tiny_conf, budget, lam0, direction):
    from agents.train import TrainConfig, train

    conf = tiny_conf("ppo", n_timesteps=1024, n_envs=4, n_steps=128)
    s = train(TrainConfig(algo="ppo", env_id=ENV_ID, conf_file=conf, run_dir=str(tmp_path / "lag"), progress=False,
                          tensorboard=False, eval_episodes=0, cost_budget=budget, lambda_init=lam0,
                          lagrangian_lr=0.01))
    if direction == "up":  # untrained PPO violates constraints: mean episode cost > 0 = budget
        assert s["lambda"] > lam0
    else:
        assert s["lambda"] == 0.0  # far under budget: pushed down to the projection at 0
    from agents.checkpoint import load_state

    assert load_state(tmp_path / "lag" / "final")["lagrangian"]["lam"] == s["lambda"]


def test_bad_budget_is_a_parameter_error():
    from cmd_env.errors import ParameterError

    env = CostPenaltyVecEnv(make_base_venv(ENV_ID, 1, seed=0))
    with pytest.raises(ParameterError, match="cost_budget"):
        LagrangianCallback(env, budget=-1.0)
    with pytest.raises(ParameterError, match="lambda_init"):
        CostPenaltyVecEnv(make_base_venv(ENV_ID, 1, seed=0), lam=float("nan"))
    with pytest.raises(ParameterError, match="lambda_max"):
        LagrangianCallback(env, budget=1.0, lam_max=-0.1)
