"""``cmd-bench train``: SB3 training on the cmd_env tasks, with checkpoints and ``--resume``.

::

    cmd-bench train --algo ppo --env cmd_env/BodyVelocity-v0 --seed 0 [--timesteps N]
                    [--n-envs N] [--config configs/agents/ppo.yml] [--run-dir DIR]
                    [--checkpoint-freq STEPS] [--resume]
                    [--residual backstepping|lqr [--residual-scale 0.3]]
                    [--cost-budget D [--lagrangian-lr 0.05] [--lambda-init 0] [--lambda-max L]]
                    [--safety project [--safety-rate 10] [--safety-margin 0.999] [--safety-penalty 0.4]]
                    [--export DIR]

Hyperparameters come from the rl-baselines3-zoo YAML file of the algorithm, keyed by env ID
(:mod:`agents.hyperparams`); ``--timesteps`` / ``--n-envs`` override ``n_timesteps`` /
``n_envs``. The env is the batched analytic SB3 ``VecEnv`` where the ID allows (every analytic
ID; every SB3 algorithm takes a ``VecEnv``), else a ``DummyVecEnv`` of single envs (MuJoCo).
``--residual`` trains a correction on top of a base controller (:mod:`agents.residual`);
``--cost-budget`` turns on the Lagrangian penalty (:mod:`agents.lagrangian`); ``--safety project``
trains with the projection safety layer in the loop (:mod:`agents.safety`). The run directory
layout, checkpoint contents and resume semantics are in :mod:`agents.checkpoint`.

Seeding: ``stable_baselines3.common.utils.set_random_seed(seed)`` (python, numpy, torch), the
model's ``seed``, and env ``i`` seeded ``seed + i``; the same seed and budget give the same
weights (tested). Device: CPU (the MLPs are small; torch threads as set by the caller,
``OMP_NUM_THREADS``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cmd_env.errors import CMDError, ParameterError

RESIDUAL_KINDS = ("backstepping", "lqr")


@dataclass
class TrainConfig:
    """Arguments of :func:`train` (the CLI flags, same names)."""

    algo: str
    env_id: str
    seed: int = 0
    timesteps: int | None = None
    n_envs: int | None = None
    conf_file: str | None = None
    run_dir: str | None = None
    checkpoint_freq: int = 10_000
    keep_checkpoints: int = 2
    resume: bool = False
    progress: bool = True
    tensorboard: bool = True
    eval_episodes: int = 5
    eval_seed: int = 1000
    residual: str | None = None
    residual_scale: float = 0.3
    cost_budget: float | None = None
    lagrangian_lr: float = 0.05
    lambda_init: float = 0.0
    lambda_max: float | None = None
    safety: str | None = None
    safety_rate: float = 10.0
    safety_margin: float = 0.999
    safety_torque_margin: float = 1.0
    safety_penalty: float = 0.4
    init_from: str | None = None
    export: str | None = None
    verbose: int = 0


#: the layer's settings (TrainConfig fields; their defaults: the unnamed configuration)
SAFETY_SETTINGS = ("safety_rate", "safety_margin", "safety_torque_margin", "safety_penalty")


def run_tag(algo: str, residual: str | None = None, constrained: bool = False, action_mode: str | None = None,
            safety: str | None = None, safety_margin: float | None = None, safety_torque_margin: float | None = None
            ) -> str:
    """The name of a training configuration: ``ppo``, ``ppo-res-backstepping``, ``ppo-lag``,
    ``ppo-res-lqr-lag``, ``ppo-w`` (env ``action_mode: w``, the PFL inputs; ``-u`` for the body
    forces; the default torque mode adds nothing), ``ppo-proj`` (safety layer ``project``; margins
    other than the defaults 0.999 / 1 are named, ``ppo-proj-m0.25-t0.25``, so two margin settings
    never share a name -- other settings, e.g. the layer's rate or the training reward, are not in
    the tag): the run
    directory's first level and the leaderboard entry name of its seeds
    (:func:`cmd_env.evaluation.entries.agent_entry`)."""
    mode = f"-{action_mode}" if action_mode not in (None, "torque") else ""
    tag = algo + mode + (f"-res-{residual}" if residual else "") + ("-lag" if constrained else "")
    tag += "-proj" if safety == "project" else f"-{safety}" if safety else ""
    if safety:
        defaults = TrainConfig.__dataclass_fields__
        for v, key, short in ((safety_margin, "safety_margin", "m"), (safety_torque_margin, "safety_torque_margin", "t")):
            if v is not None and float(v) != defaults[key].default:
                tag += f"-{short}{float(v):.12g}"
    return tag


def env_dir_name(env_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", env_id.split("/")[-1])


def default_run_dir(algo: str, env_id: str, seed: int, residual: str | None = None,
                    constrained: bool = False, action_mode: str | None = None, safety: str | None = None,
                    margins: tuple = (None, None)) -> Path:
    from cmd_env import repo_root

    return (repo_root() / "runs" / run_tag(algo, residual, constrained, action_mode, safety, *margins) / env_dir_name(env_id)
            / f"seed{seed}")


def make_base_policy(kind: str, env_id: str, env_kwargs: dict):
    """The base controller ``kind`` for ``env_id`` from the evaluation package's entries."""
    if kind not in RESIDUAL_KINDS:
        raise ParameterError("residual", kind, f"one of {RESIDUAL_KINDS}")
    try:
        from cmd_env.evaluation.entries import baseline_policy
    except ImportError:
        raise ParameterError("residual", kind, "available once cmd_env.evaluation.entries.baseline_policy exists",
                             "this checkout has no cmd_env.evaluation yet") from None
    import gymnasium

    import cmd_env.envs  # noqa: F401

    return baseline_policy(gymnasium.make(env_id, **env_kwargs), kind)


def _check(cfg: TrainConfig, custom_base: bool = False) -> None:
    from agents.hyperparams import algo_class

    algo_class(cfg.algo)
    if not isinstance(cfg.seed, int) or cfg.seed < (-1 if cfg.resume else 0):
        raise ParameterError("seed", cfg.seed, "an integer >= 0")
    if cfg.timesteps is not None and cfg.timesteps < 1:
        raise ParameterError("timesteps", cfg.timesteps, "an integer >= 1")
    if cfg.n_envs is not None and cfg.n_envs < 1:
        raise ParameterError("n_envs", cfg.n_envs, "an integer >= 1")
    if cfg.checkpoint_freq < 1:
        raise ParameterError("checkpoint_freq", cfg.checkpoint_freq, "an integer >= 1 (env steps)")
    if cfg.keep_checkpoints < 1:
        raise ParameterError("keep_checkpoints", cfg.keep_checkpoints, "an integer >= 1")
    if cfg.eval_episodes < 0:
        raise ParameterError("eval_episodes", cfg.eval_episodes, "an integer >= 0")
    if cfg.residual is not None and cfg.residual not in RESIDUAL_KINDS + (("custom",) if custom_base else ()):
        raise ParameterError("residual", cfg.residual, f"one of {RESIDUAL_KINDS}")
    if cfg.safety is not None:
        from agents.safety import KINDS

        if cfg.safety not in KINDS:
            raise ParameterError("safety", cfg.safety, f"one of {KINDS}")
        if cfg.residual is not None:
            raise ParameterError("safety", cfg.safety, "no --residual (the layer would project the residual's "
                                 "correction; wrap a ResidualPolicy in agents.safety.SafePolicy in Python)")
        for key, ok, what in (("safety_margin", lambda v: 0 < v <= 1, "a factor in (0, 1] on the spec's bounds"),
                              ("safety_torque_margin", lambda v: 0 < v <= 1, "a factor in (0, 1] on the torque limit"),
                              ("safety_rate", lambda v: math.isfinite(v) and v > 0, "a finite rate > 0 [1/s]"),
                              ("safety_penalty", lambda v: math.isfinite(v) and v >= 0, "a finite weight >= 0")):
            v = getattr(cfg, key)
            if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and ok(float(v))):
                raise ParameterError(key, v, what)
    else:
        defaults = TrainConfig.__dataclass_fields__
        for key in SAFETY_SETTINGS:
            if getattr(cfg, key) != defaults[key].default:
                raise ParameterError(key, getattr(cfg, key), f"its default {defaults[key].default} without --safety "
                                     "(the layer's settings need --safety project)")


def _versions() -> dict:
    import stable_baselines3
    import torch

    import cmd_env

    out = {"cmd_env": cmd_env.__version__, "stable_baselines3": stable_baselines3.__version__,
           "torch": torch.__version__}
    try:
        import sb3_contrib

        out["sb3_contrib"] = sb3_contrib.__version__
    except ImportError:
        pass
    return out


def ck_read(run_dir):
    from agents.checkpoint import read_run_config

    return read_run_config(run_dir)


class _Training:
    """One training run (built by :func:`train`)."""

    def __init__(self, cfg: TrainConfig, base_policy=None):
        from agents import checkpoint as ck
        from agents.hyperparams import ON_POLICY, load_hyperparams, resolve
        from agents.vec import env_dt
        from cmd_env.provenance import git_commit

        self.ck = ck
        if cfg.run_dir:
            run_dir = Path(cfg.run_dir)
        else:
            mode = (load_hyperparams(cfg.algo, cfg.env_id, cfg.conf_file).get("env_kwargs") or {}).get("action_mode")
            run_dir = default_run_dir(cfg.algo, cfg.env_id, max(cfg.seed, 0), cfg.residual,
                                      cfg.cost_budget is not None, mode, cfg.safety,
                                      (cfg.safety_margin, cfg.safety_torque_margin))
        self.run_dir = run_dir
        self.base_policy = base_policy
        self.custom_base = base_policy is not None
        self.resumed_from = None
        self.final_done = False
        if cfg.resume:
            saved = ck.read_run_config(run_dir)  # raises a ParameterError if there is no run here
            if cfg.seed == -1:
                cfg = dataclasses.replace(cfg, seed=saved["seed"])
            for key in ("algo", "env_id", "seed"):
                if getattr(cfg, key) != saved[key]:
                    raise ParameterError(key, getattr(cfg, key), f"{saved[key]!r} (the run being resumed)")
            self.saved = saved
            target = cfg.timesteps if cfg.timesteps is not None else saved["timesteps"]
            cfg = dataclasses.replace(cfg, **{k: saved.get(k, getattr(cfg, k)) for k in (
                "n_envs", "residual", "residual_scale", "cost_budget", "lagrangian_lr", "lambda_init", "lambda_max",
                "safety", "safety_rate", "safety_margin", "safety_torque_margin", "safety_penalty", "init_from", "checkpoint_freq", "keep_checkpoints", "eval_episodes", "eval_seed")})
            cfg.timesteps = target
            raw = saved["hyperparams"]
            self.hp = resolve(cfg.algo, raw, n_timesteps=target, n_envs=saved["n_envs"])
            # continue from the newest complete state: the last checkpoint or the final model
            # (a finished run resumed with a larger --timesteps continues from its final model)
            final = run_dir / "final"
            cands = [c for c in (ck.latest_checkpoint(run_dir), final) if c is not None and (c / "meta.json").is_file()]
            self.resumed_from = max(cands, key=ck.checkpoint_timesteps) if cands else None
            self.final_done = self.resumed_from is not None and ck.checkpoint_timesteps(self.resumed_from) >= target
        else:
            if (run_dir / "config.yml").exists():
                raise ParameterError("run_dir", str(run_dir), "a new directory (it holds a run)",
                                     "pass --resume to continue it or --run-dir for a new one")
            raw = load_hyperparams(cfg.algo, cfg.env_id, cfg.conf_file)
            self.hp = resolve(cfg.algo, raw, n_timesteps=cfg.timesteps, n_envs=cfg.n_envs)
            cfg.timesteps, cfg.n_envs = self.hp.n_timesteps, self.hp.n_envs
        self.cfg = cfg
        self.on_policy = cfg.algo in ON_POLICY
        self.dt = env_dt(cfg.env_id, self.hp.env_kwargs)
        # a residual's agent acts at the task's default period (the plain agents'), the base at
        # the env's dt (agents/residual.py); runs made before that design: both at dt
        self.agent_dt = None
        if cfg.residual is not None:
            self.agent_dt = self.saved.get("residual_agent_dt") if cfg.resume else env_dt(cfg.env_id)
        if cfg.resume:
            self.run_config = dict(self.saved)
            self.run_config["timesteps"] = cfg.timesteps
            done = 0 if self.resumed_from is None else ck.checkpoint_timesteps(self.resumed_from)
            self.run_config.setdefault("resumes", []).append({"timesteps_done": done, "commit": git_commit()})
        else:
            self.run_config = {
                "algo": cfg.algo, "env_id": cfg.env_id, "seed": cfg.seed, "timesteps": cfg.timesteps,
                "n_envs": cfg.n_envs, "dt": self.dt, "conf_file": str(cfg.conf_file or "default"),
                "hyperparams": raw, "env_kwargs": self.hp.env_kwargs, "residual": cfg.residual,
                "residual_scale": cfg.residual_scale, "residual_agent_dt": self.agent_dt, "cost_budget": cfg.cost_budget,
                "lagrangian_lr": cfg.lagrangian_lr, "lambda_init": cfg.lambda_init, "lambda_max": cfg.lambda_max,
                "safety": cfg.safety, "safety_rate": cfg.safety_rate, "safety_margin": cfg.safety_margin,
                "safety_torque_margin": cfg.safety_torque_margin, "safety_penalty": cfg.safety_penalty,
                "init_from": self._init_source(cfg),
                "checkpoint_freq": cfg.checkpoint_freq, "keep_checkpoints": cfg.keep_checkpoints,
                "eval_episodes": cfg.eval_episodes, "eval_seed": cfg.eval_seed,
                "commit": git_commit(), "versions": _versions(), "resumes": [],
            }

    @staticmethod
    def _init_source(cfg):
        """``--init-from DIR``: the finished run / artifact whose final model (weights, optimizer
        state) and normaliser statistics the run starts from; same algo and env ID."""
        if cfg.init_from is None:
            return None
        src = Path(cfg.init_from)
        if not (src / "final" / "model.zip").is_file():
            raise ParameterError("init_from", str(src), "a finished run or artifact (final/model.zip)")
        sc = ck_read(src)
        for key in ("algo", "env_id"):
            if sc.get(key) != getattr(cfg, key):
                raise ParameterError(f"init_from {key}", sc.get(key), f"{getattr(cfg, key)!r} (this run's)")
        from cmd_env.evaluation.entries import _rel

        return {"path": _rel(src), "timesteps": sc.get("timesteps"), "commit": sc.get("commit"),
                "safety": sc.get("safety"), "residual": sc.get("residual"), "cost_budget": sc.get("cost_budget")}

    # ------------------------------------------------------------------------------------------
    def base(self):
        if self.base_policy is None:
            self.base_policy = make_base_policy(self.cfg.residual, self.cfg.env_id, self.hp.env_kwargs)
        return self.base_policy

    def build_env(self, seed: int):
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

        from agents.lagrangian import CostPenaltyVecEnv
        from agents.residual import ResidualVecEnv
        from agents.vec import make_base_venv, make_gym_vector_env

        cfg, hp = self.cfg, self.hp
        if cfg.residual is not None:
            vec = make_gym_vector_env(cfg.env_id, cfg.n_envs, hp.env_kwargs)
            # one base per env (an error ends that env's episode only), unless a custom batched base
            one = {"base": self.base()} if self.custom_base else {
                "base_factory": lambda: make_base_policy(cfg.residual, cfg.env_id, hp.env_kwargs)}
            venv = ResidualVecEnv(vec, **one, scale=cfg.residual_scale, env_dt=self.dt, agent_dt=self.agent_dt)
            venv.seed(seed)
        else:
            venv = make_base_venv(cfg.env_id, cfg.n_envs, seed, hp.env_kwargs)
        self.safety_layer = None
        if cfg.safety is not None:
            from agents.safety import SafetyVecEnv, make_layer

            self.safety_layer = make_layer(venv, cfg.safety, barrier_rate=cfg.safety_rate, margin=cfg.safety_margin,
                                           torque_margin=cfg.safety_torque_margin)
            venv = SafetyVecEnv(venv, self.safety_layer, penalty=cfg.safety_penalty)
        if not venv.env_is_wrapped(Monitor)[0]:
            venv = VecMonitor(venv)
        self.penalty = None
        if cfg.cost_budget is not None:
            venv = self.penalty = CostPenaltyVecEnv(venv, cfg.lambda_init)
        self.vec_normalize = None
        if hp.normalize:
            src = None if self.resumed_from is None else self.resumed_from / "vecnormalize.pkl"
            if src is not None and src.is_file():
                venv = VecNormalize.load(str(src), venv)
                venv.training = True
            else:
                venv = VecNormalize(venv, **hp.normalize_kwargs)
                if cfg.init_from is not None and (Path(cfg.init_from) / "final" / "vecnormalize.pkl").is_file():
                    from agents.policy import load_vec_normalize

                    src = load_vec_normalize(Path(cfg.init_from) / "final" / "vecnormalize.pkl")
                    venv.obs_rms, venv.ret_rms = src.obs_rms, src.ret_rms  # continue its statistics
            self.vec_normalize = venv
        return venv

    def build_model(self, venv):
        from stable_baselines3.common.utils import set_random_seed

        from agents.hyperparams import algo_class
        from agents.residual import zero_init_last_layer

        cfg, hp = self.cfg, self.hp
        cls = algo_class(cfg.algo)
        tb = str(self.run_dir / "tb") if cfg.tensorboard else None
        if self.resumed_from is not None:
            model = cls.load(self.resumed_from / "model.zip", env=venv, device="cpu", tensorboard_log=tb,
                             verbose=cfg.verbose)
            if not self.on_policy and (self.resumed_from / "replay_buffer.pkl").is_file():
                model.load_replay_buffer(self.resumed_from / "replay_buffer.pkl")
            state = self.ck.load_state(self.resumed_from)
            self.ck.restore_rng_state(model, state["rng"])
            if self.penalty is not None and state.get("lagrangian"):
                self.penalty.load_state(state["lagrangian"])
            return self._quiet_logger(model, tb)
        set_random_seed(cfg.seed)
        kwargs = dict(hp.model_kwargs)
        noise = hp.make_action_noise(venv.action_space.shape[0])
        if noise is not None:
            kwargs["action_noise"] = noise
        model = cls(env=venv, seed=cfg.seed, device="cpu", tensorboard_log=tb, verbose=cfg.verbose, **kwargs)
        if cfg.init_from is not None:  # weights and optimizer state of the source's final model
            model.set_parameters(str(Path(cfg.init_from) / "final" / "model.zip"), exact_match=True, device="cpu")
        if cfg.residual is not None:
            zero_init_last_layer(model)
        return self._quiet_logger(model, tb)

    def _quiet_logger(self, model, tb):
        """Without TensorBoard, a logger that writes nothing to disk (``stdout`` with ``-v 1``):
        SB3's default would create an empty ``SB3-<date>`` directory in the system temp dir on
        every ``learn``."""
        if tb is None:
            import sys

            from stable_baselines3.common.logger import HumanOutputFormat, Logger

            model.set_logger(Logger(None, [HumanOutputFormat(sys.stdout)] if self.cfg.verbose else []))
        return model

    def save(self, model, dest: Path) -> None:
        self.ck.save_checkpoint(dest, model, self.vec_normalize, self.penalty, replay_buffer=not self.on_policy)

    def run(self) -> dict:
        from agents.lagrangian import LagrangianCallback

        cfg, ck = self.cfg, self.ck
        if cfg.residual is not None:
            self.base()  # fail before anything is written when the base is unavailable
        self.run_dir.mkdir(parents=True, exist_ok=True)
        for stale in (self.run_dir / "checkpoints").glob(".tmp-*") if (self.run_dir / "checkpoints").is_dir() else []:
            import shutil

            shutil.rmtree(stale, ignore_errors=True)
        ck.write_run_config(self.run_dir, self.run_config)
        done = 0 if self.resumed_from is None else ck.checkpoint_timesteps(self.resumed_from)
        venv = self.build_env(cfg.seed + done)
        try:
            model = self.build_model(venv)
            if not self.final_done:
                callbacks = [_CheckpointCallback(self, cfg.checkpoint_freq, self.on_policy)]
                lag = None
                if self.penalty is not None:
                    lag = LagrangianCallback(self.penalty, cfg.cost_budget, cfg.lagrangian_lr, lam_max=cfg.lambda_max)
                    callbacks.append(lag)
                remaining = max(0, cfg.timesteps - done)
                if remaining > 0:
                    model.learn(total_timesteps=remaining, callback=callbacks, progress_bar=cfg.progress,
                                tb_log_name="run", reset_num_timesteps=self.resumed_from is None)
                self.save(model, self.run_dir / "final")
            elif self.resumed_from.name != "final":  # a checkpoint already past the target
                self.save(model, self.run_dir / "final")
            summary = {"run_dir": str(self.run_dir), "algo": cfg.algo, "env_id": cfg.env_id, "seed": cfg.seed,
                       "target_timesteps": cfg.timesteps, "timesteps": int(model.num_timesteps),
                       "resumed_from_timesteps": done if self.resumed_from is not None else None}
            if self.penalty is not None:
                summary["lambda"] = self.penalty.lam
            if self.safety_layer is not None:
                summary["safety_stages"] = self.safety_layer.stage_fractions()  # this session's training steps
            if cfg.eval_episodes > 0:
                from agents.evaluate import quick_evaluate

                ev = quick_evaluate(self.policy(model), cfg.env_id, cfg.eval_episodes, cfg.eval_seed,
                                    self.hp.env_kwargs)
                ck.write_json(self.run_dir / "eval.json", ev)
                summary["eval"] = {k: ev[k] for k in ("mean_return", "mean_length", "fall_fraction",
                                                      "mean_cost_per_step") if k in ev}
            ck.write_json(self.run_dir / "summary.json", summary)
            if cfg.export:
                from agents.artifact import export_artifact

                summary["artifact"] = str(export_artifact(self.run_dir, cfg.export))
            return summary
        finally:
            venv.close()

    def policy(self, model):
        import copy

        from agents.policy import ResidualPolicy, SB3Policy

        vn = None
        if self.vec_normalize is not None:
            vn = copy.copy(self.vec_normalize)
            vn.training = False
        agent = SB3Policy(model, vn, dt=self.dt)
        if self.safety_layer is not None:
            from agents.safety import SafePolicy

            return SafePolicy(agent, self.safety_layer.fresh())
        if self.cfg.residual is None:
            return agent
        from agents.residual import inner_steps

        return ResidualPolicy(self.base(), agent, self.cfg.residual_scale, hold=inner_steps(self.agent_dt, self.dt))


def _callback_base():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


class _CheckpointCallback(_callback_base()):
    """Saves a checkpoint every ``freq`` env steps: at rollout start for on-policy algorithms
    (just after an update, so no collected data is lost), at a step otherwise."""

    def __init__(self, training: _Training, freq: int, on_policy: bool):
        super().__init__(0)
        self.training, self.freq, self.on_policy = training, int(freq), on_policy
        self.last = None

    def _maybe_save(self):
        if self.last is None:
            self.last = self.num_timesteps
        if self.num_timesteps - self.last >= self.freq:
            t = self.training
            t.save(self.model, t.run_dir / "checkpoints" / f"{t.ck.CKPT_PREFIX}{self.num_timesteps:012d}")
            t.ck.prune(t.run_dir, t.cfg.keep_checkpoints)
            self.last = self.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.on_policy:
            self._maybe_save()

    def _on_step(self) -> bool:
        if not self.on_policy:
            self._maybe_save()
        return True


def train(cfg: TrainConfig, base_policy=None) -> dict:
    """Train (or resume) one run; returns its summary (also ``<run_dir>/summary.json``).
    ``base_policy``: the base of a residual run as a ``Policy`` object (default: the
    ``--residual`` kind from the evaluation package's entries)."""
    _check(cfg, custom_base=base_policy is not None)
    if base_policy is not None and cfg.residual is None:
        cfg = dataclasses.replace(cfg, residual="custom")
    return _Training(dataclasses.replace(cfg), base_policy).run()


def build_parser() -> argparse.ArgumentParser:
    from agents.hyperparams import ALGOS

    p = argparse.ArgumentParser(prog="cmd-bench train", description="Train an SB3 agent on a cmd_env task "
                                "(hyperparameters: rl-zoo YAML keyed by env ID, configs/agents/<algo>.yml).")
    p.add_argument("--algo", required=True, choices=sorted(ALGOS))
    p.add_argument("--env", required=True, dest="env_id", help="env ID, e.g. cmd_env/BodyVelocity-v0")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0; with --resume: the run's)")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: n_timesteps of the YAML)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: n_envs of the YAML)")
    p.add_argument("--config", dest="conf_file", default=None, help="rl-zoo YAML file (default configs/agents/<algo>.yml)")
    p.add_argument("--run-dir", default=None, help="run directory (default runs/<algo>/<Task-vN>/seed<N>)")
    p.add_argument("--checkpoint-freq", type=int, default=10_000, help="env steps between checkpoints")
    p.add_argument("--keep-checkpoints", type=int, default=2)
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its last checkpoint")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    p.add_argument("--no-tensorboard", dest="tensorboard", action="store_false")
    p.add_argument("--eval-episodes", type=int, default=5, help="quick evaluation episodes at the end (0: none)")
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--residual", choices=RESIDUAL_KINDS, default=None, help="train a residual on this base controller")
    p.add_argument("--residual-scale", type=float, default=0.3, help="a = clip(a_base + scale * a_agent)")
    p.add_argument("--cost-budget", type=float, default=None,
                   help="Lagrangian constraint: episode cost budget (enables the penalty r - lambda c)")
    p.add_argument("--lagrangian-lr", type=float, default=0.05)
    p.add_argument("--lambda-init", type=float, default=0.0)
    p.add_argument("--lambda-max", type=float, default=None,
                   help="cap of the multiplier (0.25 = w_alive / 4 constraints: falling never pays; default none)")
    p.add_argument("--safety", choices=("project",), default=None,
                   help="train with the projection safety layer in the loop (agents/safety.py; entry tag -proj)")
    p.add_argument("--safety-rate", type=float, default=10.0, help="the layer's tilt-barrier rate p [1/s]")
    p.add_argument("--safety-margin", type=float, default=0.999, help="the layer's bounds are margin x the spec's")
    p.add_argument("--safety-torque-margin", type=float, default=1.0,
                   help="the layer's torque box is this factor x the torque limit (the action scale stays tau_max)")
    p.add_argument("--safety-penalty", type=float, default=0.4,
                   help="training reward r - W min(1, mean (a - a_safe)^2): the incentive to act inside the safe set")
    p.add_argument("--init-from", default=None, metavar="DIR",
                   help="start from the final model and normaliser of this finished run / artifact (same algo, env)")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="when done, copy the run's artifact (config, final model, normaliser; <= 1 MB) to DIR")
    p.add_argument("-v", "--verbose", type=int, default=0)
    return p


def main(argv=None) -> int:
    import gymnasium

    args = build_parser().parse_args(argv)
    kwargs = vars(args)
    if kwargs["seed"] is None:
        kwargs["seed"] = -1 if kwargs["resume"] else 0  # -1: take the resumed run's seed
    cfg = TrainConfig(**kwargs)
    try:
        summary = train(cfg)
    except (CMDError, gymnasium.error.Error) as exc:
        print(f"cmd-bench train: error: {exc}", file=sys.stderr)
        return 2
    ev = summary.get("eval")
    msg = f"trained {summary['algo']} on {summary['env_id']} seed {summary['seed']}: {summary['timesteps']} steps"
    if ev:
        msg += (f"; eval ({cfg.eval_episodes} episodes): return {ev['mean_return']:.2f}, "
                f"falls {ev['fall_fraction']:.0%}, cost/step {ev['mean_cost_per_step']:.3f}")
    print(msg + f"\nrun directory: {summary['run_dir']}")
    if summary.get("artifact"):
        print(f"artifact: {summary['artifact']}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
