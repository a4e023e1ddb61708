"""Constraint-aware learning: a Lagrangian penalty on the env's constraint cost.

The constrained problem (CMDP) is ``max J_r  s.t.  J_c <= d`` with ``J_c`` the expected
episode cost, the sum over the episode of ``info["cost"]`` (the number of the paper's
constraints violated that step: |theta_p|, v_x_dot, phi_ddot, wheel torque; see docs/envs.md) and
``d`` the budget (``cost_budget``, cost units per episode). Its Lagrangian relaxation trains any
SB3 algorithm on the penalised reward

    r' = r - lambda * c                                    (:class:`CostPenaltyVecEnv`)

and updates the multiplier by projected gradient ascent on the dual, once per rollout:

    lambda <- min(lambda_max, max(0, lambda + lr * (mean episode cost - d)))   (:class:`LagrangianCallback`)

over the episodes completed since the last update (none completed: no update). ``lambda_max``
(default: none) caps the multiplier. Why a cap: the budget is per episode and a fall ends the
episode, so a large multiplier makes falling the cheapest way to meet the budget -- measured: with
no cap (budget 5, lr 0.005, 200 k steps on BodyVelocity) lambda reached 8.3-8.6 and both seeds run learned
to fall at once (falls 100 %). With ``lambda_max * c_max <= w_alive`` (``c_max`` = 4 constraints,
``w_alive`` = 1: ``lambda_max = 0.25``) a step that violates every bound still earns
``w_alive - lambda c >= 0``, the envs' own rule that staying up never pays less than falling. Choices, and
why: one critic on the penalised reward (not a separate cost critic): it works unchanged with
every SB3 algorithm, on- and off-policy, and with ``VecNormalize`` (which sees ``r'``); the
budget is undiscounted per-episode cost as in Safety Gym / OmniSafe's ``cost_limit``; the
multiplier is plain (not log-parameterised) so the update is the textbook one and its effect
is testable in closed form. The multiplier and its episode statistics are saved in checkpoints.
The wrapped env reports the unpenalised reward in ``info["reward_task"]`` and keeps
``info["cost"]``; put ``VecMonitor`` below this wrapper so logged returns are the task's.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper

from cmd_env.errors import ParameterError


class CostPenaltyVecEnv(VecEnvWrapper):
    """``r' = r - lambda * info["cost"]`` per env and step; collects episode costs."""

    def __init__(self, venv, lam: float = 0.0):
        super().__init__(venv)
        if not (np.isfinite(lam) and lam >= 0):
            raise ParameterError("lambda_init", lam, "a finite number >= 0")
        self.lam = float(lam)
        self._ep_cost = np.zeros(self.num_envs)
        self.completed_costs: list[float] = []  # episode costs since the last multiplier update

    def reset(self):
        self._ep_cost[:] = 0.0
        return self.venv.reset()

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        cost = np.array([float(info.get("cost", 0.0)) for info in infos])
        if not np.all(np.isfinite(cost)):
            raise ParameterError("info['cost']", cost, "finite numbers")
        out = (rew.astype(np.float64) - self.lam * cost).astype(np.float32)
        self._ep_cost += cost
        for i in np.nonzero(done)[0]:
            self.completed_costs.append(float(self._ep_cost[i]))
            infos[i]["episode_cost"] = float(self._ep_cost[i])
            self._ep_cost[i] = 0.0
        for i, info in enumerate(infos):
            info["reward_task"] = float(rew[i])
        return obs, out, done, infos

    def state(self) -> dict:
        return {"lam": self.lam, "completed_costs": list(self.completed_costs)}

    def load_state(self, state: dict) -> None:
        self.lam = float(state["lam"])
        self.completed_costs = list(state.get("completed_costs", []))


def dual_update(lam: float, episode_costs, budget: float, lr: float, lam_max: float | None = None) -> float:
    """``min(lam_max, max(0, lam + lr * (mean(episode_costs) - budget)))``; unchanged if no episode."""
    costs = list(episode_costs)
    if not costs:
        return float(lam)
    out = max(0.0, float(lam) + float(lr) * (float(np.mean(costs)) - float(budget)))
    return out if lam_max is None else min(float(lam_max), out)


class LagrangianCallback(BaseCallback):
    """Updates the multiplier of a :class:`CostPenaltyVecEnv` at the end of every rollout."""

    def __init__(self, penalty_env: CostPenaltyVecEnv, budget: float, lr: float = 0.05, verbose: int = 0,
                 lam_max: float | None = None):
        super().__init__(verbose)
        if lam_max is not None and not (np.isfinite(lam_max) and lam_max >= 0):
            raise ParameterError("lambda_max", lam_max, "a finite number >= 0 (or none)")
        self.lam_max = None if lam_max is None else float(lam_max)
        if not (np.isfinite(budget) and budget >= 0):
            raise ParameterError("cost_budget", budget, "a finite number >= 0 (cost per episode)")
        if not (np.isfinite(lr) and lr > 0):
            raise ParameterError("lagrangian_lr", lr, "a finite number > 0")
        self.penalty_env, self.budget, self.lr = penalty_env, float(budget), float(lr)
        self.history: list[tuple[int, float, float]] = []  # (timesteps, mean episode cost, lambda)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        env = self.penalty_env
        costs = env.completed_costs
        if not costs:
            return
        mean_cost = float(np.mean(costs))
        env.lam = dual_update(env.lam, costs, self.budget, self.lr, self.lam_max)
        env.completed_costs = []
        self.history.append((int(self.num_timesteps), mean_cost, env.lam))
        self.logger.record("safety/episode_cost", mean_cost)
        self.logger.record("safety/lambda", env.lam)
        self.logger.record("safety/cost_budget", self.budget)
