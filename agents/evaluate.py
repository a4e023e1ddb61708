"""A quick, seeded evaluation of any ``Policy`` on an env ID (what ``train`` writes to eval.json).

This is the training side's sanity figure, not the benchmark's score: the evaluation harness
(``cmd_env.evaluation``, ``cmd-bench eval``) scores entries on the standard suites. Here:
``n_episodes`` envs of ``env_id`` (batched analytic env where possible), env ``i`` seeded
``seed + i``, each run for exactly one episode with deterministic actions. Per episode: return,
length, whether it fell / diverged, the constraint cost summed over the episode, and the RMS of
each component of ``info["tracking_error"]``. A policy that raises
:class:`~cmd_env.errors.InfeasibleError` / :class:`~cmd_env.errors.ConvergenceError` ends the
episodes still running (flagged ``policy_failed``); the evaluation itself completes.
"""

from __future__ import annotations

import numpy as np

from agents.residual import BASE_ERRORS
from agents.vec import make_gym_vector_env


def _col(info: dict, final: dict, key: str, done: np.ndarray, n: int):
    cur = info.get(key)
    fin = final.get(key) if final else None
    if cur is None and fin is None:
        return None
    rows = []
    for i in range(n):
        src = fin if (done[i] and fin is not None) else cur
        rows.append(np.asarray(src[i], dtype=np.float64))
    return np.stack(rows)


def quick_evaluate(policy, env_id: str, n_episodes: int = 5, seed: int = 1000, env_kwargs: dict | None = None
                   ) -> dict:
    """Run one deterministic episode per env (seeds ``seed .. seed + n - 1``); returns a dict
    with per-episode lists and their means (module docstring)."""
    n = int(n_episodes)
    venv = make_gym_vector_env(env_id, n, env_kwargs)
    try:
        obs, _ = venv.reset(seed=int(seed))
        policy.reset()
        ret = np.zeros(n)
        length = np.zeros(n, dtype=int)
        cost = np.zeros(n)
        track_sq = None
        fell = np.zeros(n, dtype=bool)
        failed = np.zeros(n, dtype=bool)
        active = np.ones(n, dtype=bool)
        start = np.ones(n, dtype=bool)
        while active.any():
            try:
                action, _ = policy.predict(obs, episode_start=start, deterministic=True)
            except BASE_ERRORS:
                failed |= active
                break
            obs, rew, term, trunc, info = venv.step(np.asarray(action, dtype=np.float32))
            done = np.logical_or(term, trunc)
            final = info.get("final_info", {})
            c = _col(info, final, "cost", done, n)
            e = _col(info, final, "tracking_error", done, n)
            f = _col(info, final, "fell", done, n)
            d = _col(info, final, "diverged", done, n)
            ret[active] += rew[active]
            length[active] += 1
            if c is not None:
                cost[active] += c[active]
            if e is not None:
                e = e.reshape(n, -1)
                track_sq = np.zeros_like(e) if track_sq is None else track_sq
                track_sq[active] += e[active] ** 2
            ended = active & done
            if f is not None:
                fell |= ended & (f.astype(bool) | (d.astype(bool) if d is not None else False))
            active &= ~done
            start = done
    finally:
        venv.close()
    steps = np.maximum(length, 1)
    out = {
        "env_id": env_id, "seed": int(seed), "n_episodes": n,
        "return": ret.tolist(), "length": length.tolist(), "fell": fell.tolist(),
        "policy_failed": failed.tolist(), "episode_cost": cost.tolist(),
        "mean_return": float(ret.mean()), "mean_length": float(length.mean()),
        "fall_fraction": float(fell.mean()), "mean_cost_per_step": float((cost / steps).mean()),
    }
    if track_sq is not None:
        rms = np.sqrt(track_sq / steps[:, None])
        out["tracking_rms"] = rms.tolist()
        out["mean_tracking_rms"] = rms.mean(axis=0).tolist()
    return out
