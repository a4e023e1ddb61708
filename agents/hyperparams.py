"""Algorithm registry and rl-baselines3-zoo hyperparameter files (``configs/agents/<algo>.yml``).

The files use the zoo's format unchanged, so ``python -m rl_zoo3.train --algo ppo --env
cmd_env/BodyVelocity-v0 --gym-packages cmd_env.envs --conf-file configs/agents/ppo.yml`` and
``cmd-bench train --algo ppo --env cmd_env/BodyVelocity-v0`` train on the same numbers:

* top-level keys are env IDs (``cmd_env/BodyVelocity-v0``); ``default`` is used for an ID that
  has no entry (the zoo does the same);
* ``n_timesteps``, ``n_envs``, ``policy``, ``normalize`` (bool, a dict, or a Python string
  ``"dict(norm_obs=True, norm_reward=False)"``; with ``gamma`` in the entry the normaliser uses
  it, as in the zoo), ``policy_kwargs`` (a Python string evaluated with ``dict``, ``nn``
  (``torch.nn``) and ``th`` (``torch``) in scope -- the zoo's namespace for these strings),
  ``env_kwargs`` (keyword arguments of ``gymnasium.make``), ``learning_rate`` / ``clip_range`` /
  ``clip_range_vf`` as numbers or ``lin_<x>`` (linear from x to 0), ``train_freq`` as a list,
  ``noise_type`` (``normal`` / ``ornstein-uhlenbeck``) with ``noise_std``;
* every other key is a constructor argument of the SB3 algorithm (checked against its
  signature: an unknown key raises :class:`~cmd_env.errors.ParameterError` with the closest name).

Zoo keys that wrap the env in user classes (``env_wrapper``, ``vec_env_wrapper``,
``frame_stack``, ``callback``, ``replay_buffer_class``, ``monitor_kwargs``) are refused with a
ParameterError: ``cmd-bench train`` runs the batched env, whose wrappers are fixed (use
``rl_zoo3.train`` for those).
"""

from __future__ import annotations

import copy
import difflib
import importlib
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from cmd_env import configs_dir
from cmd_env.errors import ParameterError

#: algo name -> (module, class). sb3-contrib algorithms need ``pip install sb3-contrib``.
ALGOS: dict[str, tuple[str, str]] = {
    "a2c": ("stable_baselines3", "A2C"),
    "crossq": ("sb3_contrib", "CrossQ"),
    "ddpg": ("stable_baselines3", "DDPG"),
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "tqc": ("sb3_contrib", "TQC"),
    "trpo": ("sb3_contrib", "TRPO"),
}
ON_POLICY = frozenset({"a2c", "ppo", "trpo"})
REFUSED_KEYS = ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback", "replay_buffer_class",
                "monitor_kwargs")
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
_NOT_CTOR = ("n_timesteps", "n_envs", "normalize", "env_kwargs", "noise_type", "noise_std")


def algo_class(algo: str):
    """The SB3 class of ``algo`` (``ParameterError`` with the closest name when unknown)."""
    if algo not in ALGOS:
        close = difflib.get_close_matches(algo, ALGOS, n=1)
        raise ParameterError("algo", algo, f"one of {sorted(ALGOS)}",
                             f"did you mean {close[0]!r}?" if close else "")
    module, name = ALGOS[algo]
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:
        from cmd_env.errors import MissingDependencyError

        raise MissingDependencyError(module.replace("_", "-"), purpose=f"--algo {algo}") from None


def default_conf_file(algo: str) -> Path:
    return configs_dir() / "agents" / f"{algo}.yml"


def load_hyperparams(algo: str, env_id: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """The raw YAML entry for ``env_id`` (else ``default``) of ``conf_file`` (default
    ``configs/agents/<algo>.yml``), as the zoo reads it."""
    path = Path(conf_file) if conf_file is not None else default_conf_file(algo)
    if not path.is_file():
        raise ParameterError("conf_file", str(path), "an existing rl-zoo YAML file")
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ParameterError("conf_file", str(path), "a YAML mapping env ID -> hyperparameters")
    if env_id in data:
        entry = data[env_id]
    elif "default" in data:
        entry = data["default"]
    else:
        close = difflib.get_close_matches(env_id, [str(k) for k in data], n=1)
        raise ParameterError("env", env_id, f"an env ID with an entry in {path} (or a 'default' entry)",
                             f"did you mean {close[0]!r}?" if close else "")
    if not isinstance(entry, dict):
        raise ParameterError(f"{path.name}[{env_id}]", entry, "a mapping of hyperparameters")
    return copy.deepcopy(entry)


def _eval_kwargs(key: str, text: str):
    import torch as th
    from torch import nn

    try:
        out = eval(text, {"__builtins__": {}, "dict": dict, "nn": nn, "th": th, "list": list,
                          "tuple": tuple, "True": True, "False": False, "None": None})
    except Exception as exc:  # noqa: BLE001 - a config string: report it as a config error
        raise ParameterError(key, text, "a Python expression such as \"dict(net_arch=[64, 64])\"",
                             f"{type(exc).__name__}: {exc}") from None
    if not isinstance(out, dict):
        raise ParameterError(key, text, "an expression that evaluates to a dict")
    return out


def _schedule(key: str, value):
    from stable_baselines3.common.utils import ConstantSchedule, LinearSchedule

    if isinstance(value, str):
        kind, _, x = value.partition("_")
        try:
            x0 = float(x)
        except ValueError:
            x0 = None
        if kind != "lin" or x0 is None:
            raise ParameterError(key, value, "a number or 'lin_<initial value>'")
        return LinearSchedule(x0, 0.0, 1.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(key, value, "a number or 'lin_<initial value>'")
    if value < 0:  # the zoo's convention: a negative clip range disables it
        return value
    return ConstantSchedule(float(value))


@dataclass
class Hyperparams:
    """A zoo entry resolved for SB3: what the training loop and the algorithm constructor need."""

    algo: str
    raw: dict[str, Any]
    n_timesteps: int
    n_envs: int
    normalize: bool
    normalize_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    noise: tuple[str, float] | None = None

    def make_action_noise(self, n_actions: int):
        if self.noise is None:
            return None
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        kind, std = self.noise
        cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
        return cls(mean=np.zeros(n_actions), sigma=std * np.ones(n_actions))


def resolve(algo: str, raw: dict[str, Any], n_timesteps: int | None = None, n_envs: int | None = None
            ) -> Hyperparams:
    """Turn a zoo entry into SB3 arguments (``n_timesteps`` / ``n_envs`` override the file)."""
    cls = algo_class(algo)
    hp = copy.deepcopy(raw)
    for key in REFUSED_KEYS:
        if key in hp:
            raise ParameterError(key, hp[key], "absent: cmd-bench train uses its own env wrappers",
                                 "use python -m rl_zoo3.train for custom wrappers")
    steps = n_timesteps if n_timesteps is not None else hp.get("n_timesteps")
    if steps is None:
        raise ParameterError("n_timesteps", None, "an integer >= 1 in the YAML entry or --timesteps")
    if isinstance(steps, bool) or float(steps) < 1 or float(steps) != int(float(steps)):
        raise ParameterError("n_timesteps", steps, "an integer >= 1")
    envs = n_envs if n_envs is not None else hp.get("n_envs", 1)
    if isinstance(envs, bool) or int(envs) != envs or int(envs) < 1:
        raise ParameterError("n_envs", envs, "an integer >= 1")
    norm = hp.get("normalize", False)
    norm_kwargs: dict[str, Any] = {}
    if isinstance(norm, str):
        norm_kwargs, norm = _eval_kwargs("normalize", norm), True
    elif isinstance(norm, dict):
        norm_kwargs, norm = dict(norm), True
    elif not isinstance(norm, bool):
        raise ParameterError("normalize", norm, "a bool, a dict or a Python dict string")
    if norm and "gamma" in hp:
        norm_kwargs["gamma"] = hp["gamma"]
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ParameterError("env_kwargs", env_kwargs, "a mapping of gymnasium.make keyword arguments")
    noise = None
    if "noise_type" in hp:
        kind = hp["noise_type"]
        if kind not in ("normal", "ornstein-uhlenbeck"):
            raise ParameterError("noise_type", kind, "'normal' or 'ornstein-uhlenbeck'")
        noise = (kind, float(hp.get("noise_std", 0.1)))
    model_kwargs = {k: v for k, v in hp.items() if k not in _NOT_CTOR}
    for key in ("policy_kwargs", "replay_buffer_kwargs"):
        if isinstance(model_kwargs.get(key), str):
            model_kwargs[key] = _eval_kwargs(key, model_kwargs[key])
    for key in SCHEDULE_KEYS:
        if key in model_kwargs:
            model_kwargs[key] = _schedule(key, model_kwargs[key])
    if isinstance(model_kwargs.get("train_freq"), list):
        model_kwargs["train_freq"] = tuple(model_kwargs["train_freq"])
    model_kwargs.setdefault("policy", "MlpPolicy")
    allowed = set(inspect.signature(cls.__init__).parameters) - {"self", "env"}
    for key in model_kwargs:
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1)
            raise ParameterError(key, model_kwargs[key], f"a constructor argument of {cls.__name__}",
                                 f"did you mean {close[0]!r}?" if close else "")
    return Hyperparams(algo=algo, raw=raw, n_timesteps=int(float(steps)), n_envs=int(envs), normalize=norm,
                       normalize_kwargs=norm_kwargs, env_kwargs=dict(env_kwargs), model_kwargs=model_kwargs,
                       noise=noise)
