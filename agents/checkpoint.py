"""Run directories and checkpoints: everything a killed run needs to continue.

A run directory (``cmd-bench train --run-dir DIR``, default ``runs/<algo>/<Task-vN>/seed<N>``)::

    config.yml          resolved config: algo, env ID, seed, hyperparameters (zoo entry as read),
                        env kwargs, dt, residual / constraint settings, commit, package versions,
                        and one line per resume
    checkpoints/step_<timesteps>/   (the newest ``keep`` are kept)
        model.zip           SB3 model: policy weights, optimizer state, num_timesteps, schedules
        replay_buffer.pkl   off-policy algorithms only
        vecnormalize.pkl    observation / reward normaliser statistics (if ``normalize``)
        state.pkl           RNG states (python, numpy, torch, action space), Lagrange multiplier
        meta.json           timesteps done; written last: a directory without it is incomplete
    final/              the same files for the finished model
    tb/                 TensorBoard logs (``tensorboard --logdir DIR/tb``)
    eval.json           quick evaluation of the final model (see agents.evaluate)
    summary.json        what ``train`` returned

Checkpoints are written into a temporary directory and renamed into place (``os.replace``), so a
kill at any moment leaves either the previous checkpoint or the new one, never half of one. The
envs' random streams are counter-based per env and episode and are not snapshotted mid-episode:
on resume the envs start fresh episodes, seeded with ``seed + timesteps done`` (a stream the run
has not used), so a resumed run continues the learning state exactly but is not bit-identical to
an uninterrupted run.
"""

from __future__ import annotations

import json
import pickle
import random
import shutil
from pathlib import Path

import numpy as np
import yaml

from cmd_env.provenance import atomic_dir, write_atomic

CKPT_PREFIX = "step_"


def _plain(x):
    """YAML-safe plain data (tuples -> lists, numpy scalars -> Python numbers)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, bool) or x is None:
        return x
    for t in (str, int, float):  # exact types (torch's version string is a str subclass)
        if isinstance(x, t):
            return t(x)
    return repr(x)


def write_run_config(run_dir: Path, cfg: dict) -> None:
    write_atomic(Path(run_dir) / "config.yml", yaml.safe_dump(_plain(cfg), sort_keys=False))


#: run settings added after runs were first written, with the value every run without them had:
#: a ``config.yml`` lacking one reads as that value (so an old seed and a new one of the same
#: configuration group into one entry, and a resumed old run keeps its own setting)
LATER_KEYS = {"safety_rate": 10.0, "safety_margin": 0.999, "safety_torque_margin": 1.0, "safety_penalty": 0.4}


def read_run_config(run_dir: Path) -> dict:
    path = Path(run_dir) / "config.yml"
    if not path.is_file():
        from cmd_env.errors import ParameterError

        raise ParameterError("run_dir", str(run_dir), "a cmd-bench train run directory (with config.yml)")
    with open(path, encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    for key, value in LATER_KEYS.items():
        if cfg.get(key) is None:
            cfg[key] = value
    return cfg


def write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(_plain(data), indent=2, sort_keys=True) + "\n")


def checkpoints(run_dir: Path) -> list[Path]:
    """Complete checkpoints of ``run_dir``, oldest first."""
    root = Path(run_dir) / "checkpoints"
    if not root.is_dir():
        return []
    out = [p for p in root.iterdir() if p.name.startswith(CKPT_PREFIX) and (p / "meta.json").is_file()]
    return sorted(out, key=lambda p: int(p.name[len(CKPT_PREFIX):]))


def latest_checkpoint(run_dir: Path) -> Path | None:
    ck = checkpoints(run_dir)
    return ck[-1] if ck else None


def checkpoint_timesteps(ckpt: Path) -> int:
    with open(Path(ckpt) / "meta.json", encoding="utf-8") as f:
        return int(json.load(f)["timesteps"])


def rng_state(model) -> dict:
    import torch

    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    space_rng = getattr(model.action_space, "_np_random", None)
    if space_rng is not None:
        state["action_space"] = space_rng.bit_generator.state
    return state


def restore_rng_state(model, state: dict) -> None:
    import torch

    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if "action_space" in state:
        model.action_space.np_random.bit_generator.state = state["action_space"]


def save_checkpoint(dest: Path, model, vec_normalize=None, penalty_env=None, replay_buffer: bool = False) -> Path:
    """Write a complete checkpoint to ``dest`` atomically (temp dir + rename)."""
    dest = Path(dest)
    with atomic_dir(dest) as tmp:
        model.save(tmp / "model.zip")
        if replay_buffer:
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
        if vec_normalize is not None:
            vec_normalize.save(str(tmp / "vecnormalize.pkl"))
        state = {"rng": rng_state(model), "lagrangian": None if penalty_env is None else penalty_env.state()}
        with open(tmp / "state.pkl", "wb") as f:
            pickle.dump(state, f)
        with open(tmp / "meta.json", "w", encoding="utf-8") as f:
            json.dump({"timesteps": int(model.num_timesteps)}, f)
    return dest


def prune(run_dir: Path, keep: int) -> None:
    """Delete all but the newest ``keep`` checkpoints (and stale temp dirs)."""
    ck = checkpoints(run_dir)
    for p in ck[:-keep] if keep > 0 else ck:
        shutil.rmtree(p, ignore_errors=True)


def load_state(ckpt: Path) -> dict:
    with open(Path(ckpt) / "state.pkl", "rb") as f:
        return pickle.load(f)
