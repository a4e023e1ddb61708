"""Residual policies: a base controller acts at its own period inside every agent step; the
agent adds a correction held over the agent step.

Training side, :class:`ResidualVecEnv` (an SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` of the
task made at the **base's period** ``dt_b`` (e.g. 1 ms), see :class:`agents.vec.GymnasiumVecEnv`).
One agent step (period ``dt_a = k dt_b``, e.g. 10 ms: ``k = 10`` inner steps) is::

    a_agent = the agent's action on the agent-step observation o_0        (held for k inner steps)
    for j = 0 .. k-1:
        a_env,j = clip(a_base(o_j) + scale * a_agent, -1, 1)               a_base from base.predict(o_j)
        o_{j+1}, r_j, ... = env.step(a_env,j)                              (an env whose episode ended stops)
    returns o_k (the next agent-step observation) and the aggregates below

``a_base`` is the base policy's env action (normalised, the env's own action space), ``a_agent``
the agent's action in ``[-1, 1]``, ``scale`` (default 0.3) the residual authority. The clip is
the env's own action clip, so when ``a_agent = 0`` the env receives exactly what the base alone
would send at every inner step. :func:`zero_init_last_layer` zeroes the agent's last (action)
layer, so the trained entry starts as the base controller (tested to 1e-9 along whole episodes
against the base alone stepping the env at its own period). ``k = 1`` (``agent_dt`` None or
equal to the env's ``dt``) is the base and the agent at one period.

Aggregation over the inner steps of one agent step (documented choice):

* reward: ``(1/k) sum_j r_j`` over the inner steps taken -- the inner env's reward per agent
  period, so that an agent-step reward is on the plain agents' scale at ``dt_a`` (the built-in
  rewards are per step: ``w_alive = 1`` per 10 ms step for a plain agent, ten 1 ms steps
  averaged here); an episode that ends at inner step ``j`` counts its ``j + 1`` inner rewards
  (the last agent step of an episode is shorter, not re-weighted);
* ``info["cost"]``: the same average of the inner steps' costs (constraints violated per inner
  step), so a per-episode cost budget means the same at ``dt_a`` as for a plain agent;
* termination / truncation: those of the inner step at which the episode ended (at most one per
  agent step); ``info["terminal_observation"]`` is that inner step's final observation and the
  info dict is that step's final info (with the averaged ``cost``);
* ``info["inner_steps"]``: the number of inner steps taken in this agent step (``k``, or fewer
  at an episode's end); ``info["base_action"]``: the base's action at the last of them.

An env whose episode ends at an inner step stops there: the batched env steps every env in one
compiled call and cannot step a subset, so the finished env is stepped on (zero action, results
discarded) and, at the end of the agent step, put back at the start of its next episode by
:func:`agents.vec.restart_episodes` -- exactly where the env's own autoreset would have left it
-- so every episode starts at an agent-step boundary and the agent sees every ``k``-th inner
observation of each episode from its first. This needs the batched analytic env when ``k > 1``.

Evaluation side, :class:`agents.policy.ResidualPolicy` composes the same two policies behind the
one ``Policy`` protocol at the base's period (``hold = k``: the agent acts on every ``k``-th
observation of an episode, its correction held), so ``cmd-bench eval`` steps the env at
``dt_b`` and scores the entry exactly as it was trained.

Base policies
-------------
``base``: any :class:`baselines.policy.Policy` with a batched ``predict`` on ``(N, obs_dim)``
observations (``episode_start`` marks the envs that begin an episode), e.g. the lead's
``cmd_env.evaluation.entries.baseline_policy(env, "backstepping" | "lqr")`` built on an env at
``dt_b``. The base acts once per inner step (``base.dt`` must equal the env's ``dt`` when it
declares one; checked).

Base failure: when the base raises :class:`~cmd_env.errors.InfeasibleError` or
:class:`~cmd_env.errors.ConvergenceError` at an inner step, the run goes on; the failing env's
episode ends there: ``done = True`` (terminated, not truncated), reward: the average of the
inner rewards before it plus ``failure_reward`` (default 0), the terminal observation is the
observation the base failed on, ``info["base_failed"]`` holds the error, and the env starts its
next episode at the next agent step. A batched call that raises cannot say which row failed, so
every env of that call ends its episode (a batched base also gets the envs that finished within
the agent step, on their last observation: it acts for all rows). For per-env attribution pass ``base_factory`` (a
callable returning a fresh single-env policy) instead of ``base``: the wrapper then keeps one
base per env, calls each on its own row, and ends only the envs whose base raised. When those
bases are the paper's BodyVelocity / InertialVelocity backstepping (``baseline_policy``), all of
them are stepped in one compiled call per inner step instead (:mod:`agents.residual_fast`,
``compiled_base``; bit-identical to the per-env calls, rows it does not cover deferred to them).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from agents.vec import GymnasiumVecEnv, episode_counters, final_step_infos, restart_episodes
from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError

BASE_ERRORS = (InfeasibleError, ConvergenceError)


def inner_steps(agent_dt: float | None, env_dt: float | None) -> int:
    """``k = agent_dt / env_dt`` (an integer >= 1; 1 when ``agent_dt`` is None), else a
    ParameterError naming ``agent_dt``."""
    if agent_dt is None:
        return 1
    if env_dt is None:
        raise ParameterError("env_dt", env_dt, "the env's period [s] (needed with agent_dt)")
    k = int(round(float(agent_dt) / float(env_dt)))
    if k < 1 or abs(k * float(env_dt) - float(agent_dt)) > 1e-9 * float(agent_dt):
        raise ParameterError("agent_dt", agent_dt, f"a whole multiple >= 1 of the env's (base's) period {env_dt} s")
    return k


class ResidualVecEnv(GymnasiumVecEnv):
    """The residual training env: ``a_env = clip(a_base(o) + scale * a_agent)`` with the base at
    the env's period and the agent's correction held for ``agent_dt / env dt`` inner steps
    (module docstring). ``compiled_base``: None (default) steps per-env backstepping bases in
    one compiled call when they allow it (:class:`agents.residual_fast.CompiledBackstepping`),
    False keeps the per-env calls, True requires the compiled path (ParameterError otherwise);
    ``base_path`` says which: "compiled", "per-env" or "batched" (a ``base``)."""

    def __init__(self, vector_env, base=None, *, base_factory: Callable | None = None, scale: float = 0.3,
                 failure_reward: float = 0.0, env_dt: float | None = None, agent_dt: float | None = None,
                 compiled_base: bool | None = None):
        super().__init__(vector_env)
        if (base is None) == (base_factory is None):
            raise ParameterError("base", base, "exactly one of base (batched Policy) or base_factory")
        if not (np.isfinite(scale) and scale > 0):
            raise ParameterError("scale", scale, "a finite number > 0")
        self.base = base
        self.bases = None if base_factory is None else [base_factory() for _ in range(self.num_envs)]
        self.compiled = None  # the batched compiled base (agents.residual_fast), when the bases allow it
        if compiled_base is not False and self.bases is not None:
            from agents.residual_fast import CompiledBackstepping

            self.compiled = CompiledBackstepping.from_policies(self.bases)
        if compiled_base and self.compiled is None:
            raise ParameterError("compiled_base", compiled_base, "False or None for these bases (compiled: per-env "
                                 "BodyVelocity / InertialVelocity backstepping bases of baseline_policy, no QP "
                                 "allocation, one model; agents.residual_fast)")
        self.base_path = "compiled" if self.compiled is not None else ("per-env" if self.bases is not None else "batched")
        self.scale = float(scale)
        self.failure_reward = float(failure_reward)
        dt = env_dt if env_dt is not None else getattr(getattr(vector_env, "config", None), "dt", None)
        self.dt = dt
        self.k = inner_steps(agent_dt, dt)
        self.agent_dt = None if dt is None else self.k * float(dt)
        if self.k > 1:
            episode_counters(vector_env)  # a ParameterError now if the env cannot restart an env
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
        self.n_inner_steps = 0  # inner env steps taken (all envs; discarded ones not counted)

    # ------------------------------------------------------------------------------------------
    def reset(self):
        obs = super().reset()
        self._obs = obs
        self._start[:] = True
        if self.base is not None:
            self.base.reset()
        elif self.compiled is not None:
            self.compiled.reset()
        else:
            for b in self.bases:
                b.reset()
        return obs

    def base_actions(self, obs: np.ndarray, start: np.ndarray | None = None, rows: np.ndarray | None = None
                     ) -> tuple[np.ndarray, list]:
        """``(a_base (N, m), errors)``: errors[i] is the exception of env i's base, or None.
        ``start``: the envs beginning an episode (default: the wrapper's); ``rows``: the envs
        to act for (per-env bases only; a batched base acts for all)."""
        n, m = self.num_envs, self.action_space.shape[0]
        start = self._start if start is None else start
        errors: list = [None] * n
        if self.base is not None:
            try:
                a, _ = self.base.predict(obs, episode_start=start.copy(), deterministic=True)
                return np.asarray(a, dtype=np.float64).reshape(n, m), errors
            except BASE_ERRORS as exc:
                return np.zeros((n, m)), [exc] * n
        if self.compiled is not None:
            return self.compiled.actions(obs, start, rows)
        out = np.zeros((n, m))
        for i in (range(n) if rows is None else np.nonzero(rows)[0]):
            b = self.bases[i]
            try:
                a, _ = b.predict(obs[i], episode_start=np.array([start[i]]), deterministic=True)
                out[i] = np.asarray(a, dtype=np.float64).reshape(m)
            except BASE_ERRORS as exc:
                errors[i] = exc
        return out, errors

    def step_async(self, actions):
        self._a_agent = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)

    def step_wait(self):
        n, k = self.num_envs, self.k
        res = self.scale * self._a_agent
        venv = self.vector_env
        ep0 = episode_counters(venv) if k > 1 else None
        obs = self._obs
        start = self._start.copy()
        active = np.ones(n, dtype=bool)
        ended = np.zeros(n, dtype=bool)  # the episode ended in this agent step (env or base)
        restart = np.zeros(n, dtype=bool)  # ... and the env was stepped past that end
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        rsum = np.zeros(n)
        csum = np.zeros(n)
        taken = np.zeros(n, dtype=np.int64)
        infos: list = [None] * n
        a_base = np.zeros((n, self.action_space.shape[0]))
        seen = obs  # the base's input: an env that finished keeps its last observation
        low, high = self._low, self._high
        all_on = True  # every env still in its episode (the common case: no masked updates)
        for j in range(k):
            a_b, errors = self.base_actions(seen, start, None if all_on else active)
            if errors.count(None) != n:
                failed = np.array([e is not None for e in errors]) & active
                self.n_base_failures += int(failed.sum())
                for i in np.nonzero(failed)[0]:
                    exc = errors[i]
                    infos[i] = {"terminal_observation": np.asarray(obs[i]).copy(), "TimeLimit.truncated": False,
                                "base_failed": f"{type(exc).__name__}: {exc}"}
                term |= failed
                ended |= failed
                restart |= failed  # (not reset by the env: it needs its next episode)
                active &= ~failed
                rsum[failed] += k * self.failure_reward  # (the agent reward is rsum / k)
                if all_on:  # (both may be shared with the base / the env: copies from here on)
                    a_base, seen = a_base.copy(), np.array(seen)
                all_on = False
            act = a_b + res
            np.clip(act, low, high, out=act)
            if all_on:
                a_base = a_b
            else:
                a_base[active] = a_b[active]
                act[~active] = 0.0  # (finished envs: stepped on, results discarded, restarted below)
                if k > 1 and not active.any():
                    break
                restart |= ended  # envs that ended at an earlier inner step are stepped past it
            obs, rew, te, tr, info = venv.step(act)
            fin = te | tr
            if all_on:
                seen = obs
                self.n_inner_steps += n
                rsum += rew
                if "cost" in info:
                    csum += np.asarray(info["cost"], dtype=np.float64)
                taken += 1
            else:
                seen = np.where(active[:, None], obs, seen)
                self.n_inner_steps += int(active.sum())
                rsum[active] += rew[active]
                if "cost" in info:
                    csum[active] += np.asarray(info["cost"], dtype=np.float64)[active]
                taken[active] += 1
                fin &= active
            if fin.any():
                final_step_infos(info, np.nonzero(fin)[0], te, tr, infos)
                term |= fin & te
                trunc |= fin & tr & ~te
                ended |= fin
                active &= ~fin
                if all_on:
                    a_base, seen = a_base.copy(), np.array(seen)
                all_on = False
            start[:] = False
        if restart.any():
            idx = np.nonzero(restart)[0]
            obs = obs.copy()
            obs[idx] = restart_episodes(venv, idx, ep0[idx] + 1) if k > 1 else self.reset_subset(restart)[idx]
        done = term | trunc
        rew_a = (rsum / k).astype(np.float32)
        cost = (csum / k).tolist()
        steps = taken.tolist()
        a_base = a_base.copy() if a_base is a_b else a_base  # (rows handed out: not shared with the base)
        for i in range(n):
            d = infos[i] if infos[i] is not None else {}
            d["cost"] = cost[i]
            d["inner_steps"] = steps[i]
            d["base_action"] = a_base[i]
            infos[i] = d
        self._start = done.copy()
        self._obs = obs
        return obs, rew_a, done, infos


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
