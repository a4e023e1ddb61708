"""Trained agents behind the one ``Policy`` protocol (:mod:`baselines.policy`).

* :class:`SB3Policy` -- an SB3 model plus its ``VecNormalize`` observation statistics:
  ``predict(obs)`` normalises ``obs`` exactly as during training (statistics frozen) and calls
  ``model.predict``; the action is the env's action (the SB3 model's action space is the env's).
* :class:`ResidualPolicy` -- ``clip(base(o) + scale * agent(o_held), low, high)``, the
  evaluation twin of :class:`agents.residual.ResidualVecEnv` (same formula, same clip, the
  agent's correction held for ``hold`` base periods).
* :func:`load_policy` -- the policy of a ``cmd-bench train`` run directory (final model, or
  the latest checkpoint), with its normaliser and, for a residual run, its base.

Every entry declares ``dt`` (its control period [s], the env's ``dt`` it was trained at).
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from cmd_env.errors import ParameterError


class SB3Policy:
    """A trained SB3 model (and its frozen observation normaliser) as a ``Policy``."""

    def __init__(self, model, vec_normalize=None, dt: float | None = None):
        self.model = model
        self.vec_normalize = vec_normalize
        self.dt = dt
        space = model.action_space
        self.action_low = np.asarray(space.low, dtype=np.float64)
        self.action_high = np.asarray(space.high, dtype=np.float64)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.vec_normalize is None:
            return obs
        return self.vec_normalize.normalize_obs(obs)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        action, state = self.model.predict(self.normalize(obs), state=state, episode_start=episode_start,
                                           deterministic=deterministic)
        return action, state

    def reset(self) -> None:  # MLP policies keep no state between steps
        return None


class ResidualPolicy:
    """``a = clip(base(o) + scale * agent(o_held), low, high)`` -- base and agent are ``Policy`` s.

    The evaluation twin of :class:`agents.residual.ResidualVecEnv`: ``predict`` is called at the
    base's period (the env's ``dt``); the base acts on every call, the agent on the calls
    ``0, hold, 2 hold, ...`` of each episode (counted from ``reset()`` / ``episode_start``, per
    row of a batched observation), its correction held in between -- the training env's inner
    steps, so an entry is evaluated exactly as it was trained. ``hold = 1``: both every call."""

    def __init__(self, base, agent, scale: float, low=-1.0, high=1.0, hold: int = 1):
        if not (np.isfinite(scale) and scale > 0):
            raise ParameterError("scale", scale, "a finite number > 0")
        if isinstance(hold, bool) or int(hold) != hold or hold < 1:
            raise ParameterError("hold", hold, "an integer >= 1 (base periods per agent period)")
        self.base, self.agent, self.scale = base, agent, float(scale)
        self.low, self.high = low, high
        self.hold = int(hold)
        self.dt = getattr(base, "dt", None) if self.hold > 1 else (getattr(agent, "dt", None) or getattr(base, "dt", None))
        self._count = None  # per row: calls since the episode start
        self._held = None  # per row: the agent's held action

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        rows = 1 if obs.ndim == 1 else obs.shape[0]
        if self._count is None or len(self._count) != rows:
            self._count = np.zeros(rows, dtype=np.int64)
            self._held = None
        if episode_start is not None:
            es = np.asarray(episode_start, dtype=bool).reshape(-1)
            self._count[es if es.size == rows else slice(None)] = 0
        a_base, _ = self.base.predict(observation, episode_start=episode_start, deterministic=True)
        due = self._count % self.hold == 0
        if self._held is None or due.any():
            a_res, state = self.agent.predict(observation, state=state, episode_start=episode_start,
                                              deterministic=deterministic)
            a_res = np.asarray(a_res, dtype=np.float64).reshape(rows, -1)
            if self._held is None:
                self._held = a_res.copy()
            else:
                self._held[due] = a_res[due]
        self._count += 1
        held = self._held[0] if obs.ndim == 1 else self._held
        a = np.asarray(a_base, dtype=np.float64) + self.scale * held
        return np.clip(a, self.low, self.high), state

    def reset(self) -> None:
        self.base.reset()
        self.agent.reset()
        self._count = None
        self._held = None


def load_vec_normalize(path: str | Path):
    """The ``VecNormalize`` of ``path`` (SB3's pickle) without an env, frozen (statistics not
    updated); only ``normalize_obs`` / ``normalize_reward`` are meaningful on it."""
    with open(path, "rb") as f:
        vn = pickle.load(f)
    vn.training = False
    return vn


def load_policy(run_dir: str | Path, which: str = "final", base=None, env=None):
    """The ``Policy`` of a ``cmd-bench train`` run: ``which="final"`` (the finished model) or
    ``"latest"`` (the newest checkpoint). A residual run needs its base: pass ``base`` (a
    ``Policy``) or leave it None to build it with ``cmd_env.evaluation.entries.baseline_policy``
    from the run's env ID and ``residual`` kind. A run trained with a safety layer (``safety``
    in its config) gets the same layer (:class:`agents.safety.SafePolicy`), configured from
    ``env`` (the env it will act on; default: the run's env ID and env kwargs)."""
    from agents.checkpoint import latest_checkpoint, read_run_config
    from agents.hyperparams import algo_class

    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    if which == "final":
        ckpt = run_dir / "final"
        if not (ckpt / "model.zip").is_file():
            raise ParameterError("which", which, f"'latest': {run_dir} has no final model yet")
    elif which == "latest":
        ckpt = latest_checkpoint(run_dir)
        if ckpt is None:
            raise ParameterError("run_dir", str(run_dir), "a run directory with a checkpoint")
    else:
        raise ParameterError("which", which, "'final' or 'latest'")
    model = algo_class(cfg["algo"]).load(ckpt / "model.zip", device="cpu")
    vn_path = ckpt / "vecnormalize.pkl"
    agent = SB3Policy(model, load_vec_normalize(vn_path) if vn_path.is_file() else None, dt=cfg.get("dt"))
    if cfg.get("safety"):
        from agents.safety import SafePolicy, make_layer

        if env is None:
            import gymnasium

            import cmd_env.envs  # noqa: F401

            env = gymnasium.make(cfg["env_id"], **(cfg.get("env_kwargs") or {}))
        layer = make_layer(env, cfg["safety"], barrier_rate=cfg.get("safety_rate", 10.0),
                           margin=cfg.get("safety_margin", 0.999),
                           torque_margin=cfg["safety_torque_margin"])
        if cfg.get("dt") is not None and abs(layer.dt - float(cfg["dt"])) > 1e-12:
            raise ParameterError("env.dt", layer.dt, f"the run's control period {cfg['dt']} s")
        return SafePolicy(agent, layer)
    if not cfg.get("residual"):
        return agent
    if base is None:
        from agents.train import make_base_policy

        base = make_base_policy(cfg["residual"], cfg["env_id"], cfg.get("env_kwargs") or {})
    from agents.residual import inner_steps

    # (runs before the 1 ms-in-10 ms design have no residual_agent_dt: base and agent at dt)
    hold = inner_steps(cfg.get("residual_agent_dt"), cfg.get("dt"))
    return ResidualPolicy(base, agent, cfg["residual_scale"], hold=hold)
