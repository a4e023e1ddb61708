"""Residual policies: a base controller acts inside every agent step; the agent adds a correction.

Training side, :class:`ResidualVecEnv` (an SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` of the
task, see :class:`agents.vec.GymnasiumVecEnv`). At every step, on the observations ``o`` the
agent also sees::

    a_env = clip(a_base(o) + scale * a_agent, -1, 1)        a_base from base.predict(o)

``a_base`` is the base policy's env action (normalised, the env's own action space), ``a_agent``
the agent's action in ``[-1, 1]``, ``scale`` (default 0.3) the residual authority. The clip
is the env's own action clip (the env clips any action to its box), so when ``a_agent = 0`` the
env receives exactly what the base alone would send. :func:`zero_init_last_layer` zeroes the
agent's last (action) layer, so the trained entry starts as the base controller (tested to
1e-9 along whole episodes).

Evaluation side, :class:`agents.policy.ResidualPolicy` composes the same two policies behind the
one ``Policy`` protocol.

Base policies
-------------
``base``: any :class:`baselines.policy.Policy` with a batched ``predict`` on ``(N, obs_dim)``
observations (``episode_start`` marks the envs that begin an episode), e.g. the lead's
``cmd_env.evaluation.entries.baseline_policy(env, "backstepping" | "lqr")``. The base acts at
the env's control period, once per agent step (``base.dt`` must equal the env's ``dt`` when it
declares one; checked). Running a 1 ms base inside a 10 ms agent step needs the env to step a
subset of its envs (to end one env's episode at an inner step), which the env API does not offer
yet: set the env's ``dt`` to the base's period instead.

Base failure: when ``base.predict`` raises :class:`~cmd_env.errors.InfeasibleError` or
:class:`~cmd_env.errors.ConvergenceError` the run goes on; the failing env's episode ends:
``done = True`` (terminated, not truncated), reward ``failure_reward`` (default 0), the
terminal observation is the observation the base failed on, ``info["base_failed"]`` holds the
error, and the env is reset. A batched call that raises cannot say which row failed, so every
env of that call ends its episode. For per-env attribution pass ``base_factory`` (a callable
returning a fresh single-env policy) instead of ``base``: the wrapper then keeps one base per
env, calls each on its own row, and ends only the envs whose base raised.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from agents.vec import GymnasiumVecEnv
from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError

BASE_ERRORS = (InfeasibleError, ConvergenceError)


class ResidualVecEnv(GymnasiumVecEnv):
    """The residual training env: ``a_env = clip(a_base(o) + scale * a_agent)`` (module docstring)."""

    def __init__(self, vector_env, base=None, *, base_factory: Callable | None = None, scale: float = 0.3,
                 failure_reward: float = 0.0, env_dt: float | None = None):
        super().__init__(vector_env)
        if (base is None) == (base_factory is None):
            raise ParameterError("base", base, "exactly one of base (batched Policy) or base_factory")
        if not (np.isfinite(scale) and scale > 0):
            raise ParameterError("scale", scale, "a finite number > 0")
        self.base = base
        self.bases = None if base_factory is None else [base_factory() for _ in range(self.num_envs)]
        self.scale = float(scale)
        self.failure_reward = float(failure_reward)
        dt = env_dt if env_dt is not None else getattr(getattr(vector_env, "config", None), "dt", None)
        self.dt = dt
        for b in [base] if base is not None else self.bases:
            bdt = getattr(b, "dt", None)
            if dt is not None and bdt is not None and abs(float(bdt) - float(dt)) > 1e-12:
                raise ParameterError("base.dt", bdt, f"the env's control period dt = {dt} s",
                                     "make the env with dt equal to the base controller's period")
        low, high = self.action_space.low, self.action_space.high
        self._low, self._high = low.astype(np.float64), high.astype(np.float64)
        self._obs = None
        self._start = np.ones(self.num_envs, dtype=bool)
        self.n_base_failures = 0

    # ------------------------------------------------------------------------------------------
    def reset(self):
        obs = super().reset()
        self._obs = obs
        self._start[:] = True
        if self.base is not None:
            self.base.reset()
        else:
            for b in self.bases:
                b.reset()
        return obs

    def base_actions(self, obs: np.ndarray) -> tuple[np.ndarray, list]:
        """``(a_base (N, m), errors)``: errors[i] is the exception of env i's base, or None."""
        n, m = self.num_envs, self.action_space.shape[0]
        errors: list = [None] * n
        if self.base is not None:
            try:
                a, _ = self.base.predict(obs, episode_start=self._start.copy(), deterministic=True)
                return np.asarray(a, dtype=np.float64).reshape(n, m), errors
            except BASE_ERRORS as exc:
                return np.zeros((n, m)), [exc] * n
        out = np.zeros((n, m))
        for i, b in enumerate(self.bases):
            try:
                a, _ = b.predict(obs[i], episode_start=np.array([self._start[i]]), deterministic=True)
                out[i] = np.asarray(a, dtype=np.float64).reshape(m)
            except BASE_ERRORS as exc:
                errors[i] = exc
        return out, errors

    def step_async(self, actions):
        a_agent = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        a_base, self._errors = self.base_actions(self._obs)
        self._a_base = a_base
        env_action = np.clip(a_base + self.scale * a_agent, self._low, self._high)
        super().step_async(env_action.astype(np.float32))

    def step_wait(self):
        obs, rew, done, infos = super().step_wait()
        failed = np.array([e is not None for e in self._errors])
        if failed.any():
            self.n_base_failures += int(failed.sum())
            prev = self._obs
            obs = self.reset_subset(failed)
            for i in np.nonzero(failed)[0]:
                exc = self._errors[i]
                rew[i] = self.failure_reward
                done[i] = True
                infos[i] = {"terminal_observation": np.asarray(prev[i]).copy(), "TimeLimit.truncated": False,
                            "base_failed": f"{type(exc).__name__}: {exc}", "cost": 0.0}
        for i in range(self.num_envs):
            infos[i]["base_action"] = self._a_base[i]
        self._start = done.copy()
        self._obs = obs
        return obs, rew, done, infos


def zero_init_last_layer(model) -> None:
    """Zero the weights and bias of the layer that outputs the agent's action (mean), so the
    deterministic action is 0 until training moves it: PPO / A2C / TRPO ``policy.action_net``;
    SAC / TQC / CrossQ ``actor.mu``; TD3 / DDPG the last ``Linear`` of ``actor.mu`` (and the
    target actor, copied)."""
    import torch as th
    from torch import nn

    policy = model.policy
    if hasattr(policy, "action_net"):
        layers = [policy.action_net]
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
        mu = policy.actor.mu
        layers = [mu] if isinstance(mu, nn.Linear) else [m for m in mu.modules() if isinstance(m, nn.Linear)][-1:]
    else:
        raise ParameterError("model", type(model).__name__, "an SB3 model with action_net or actor.mu")
    if not layers or not isinstance(layers[0], nn.Linear):
        raise ParameterError("model", type(model).__name__, "an action layer that is nn.Linear")
    with th.no_grad():
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()
    if getattr(policy, "actor_target", None) is not None:
        policy.actor_target.load_state_dict(policy.actor.state_dict())
