"""Export an entry into a bundle the robot-side runtime (:mod:`cmd_env.hardware.runtime`) runs.

    cmd-bench export sb3 --model runs/ppo.zip --algo ppo --env-id cmd_env/BodyVelocity-v0 \\
        [--vecnormalize runs/vecnormalize.pkl] --out runs/bundles/ppo
    cmd-bench export sb3 --run runs/ppo/Balance-v0/seed0 --out runs/bundles/ppo-balance   # a train run
    cmd-bench export controller --controller backstepping --task BodyVelocity --dt 0.005 \\
        [--preset paper] [--set K_v=5] --out runs/bundles/bs

SB3 policies (PPO, A2C, SAC, TD3 with an MLP actor on a flat Box observation): the
deterministic actor -- VecNormalize observation normalisation (if given), the hidden layers,
the output layer, the tanh squash and action unscaling (SAC/TD3) or the clip to the action
bounds (PPO/A2C) -- is written twice: as an ONNX graph (``torch.onnx.export``, the
TorchScript exporter, opset 17) and as its layer weights (``weights.npz``) for the numpy
runtime. Only ``action_mode="torque"`` envs are exported (the runtime maps ``a -> a tau_max``).

Model-based controllers (backstepping: the task picks body-velocity, inertial-velocity or
position -- Balance is position control of the start pose; LQR: BodyVelocity/Balance) export
their configuration: params, gains, control period; the LQR bundle also stores ``K``, which the
robot side recomputes and compares.

Metadata (``metadata.json``): format, kind, env_id/task/env_version, dt, n_w, params,
constraint_spec (the env's ``constraint_spec.bounds()`` when the env has one, else its
constraint config), observation (names, units, bounds, normalisation), action (mode, bounds,
squash, tau_max), network (files, activations) or controller (name, gains), commit
(:func:`cmd_env.provenance.git_commit`). Files are written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import warnings
from pathlib import Path

import numpy as np

from cmd_env.errors import CMDError, ParameterError
from cmd_env.hardware.runtime import BUNDLE_FORMAT, CONTROLLER_FOR_TASK
from cmd_env.provenance import git_commit, write_atomic

ONNX_OPSET = 17


class ExportError(CMDError, ValueError):
    """A policy this exporter cannot export (the message names the unsupported part)."""


# ----------------------------------------------------------------------------- env description
def _env_description(env_id: str, env_kwargs: dict | None = None) -> dict:
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401 - registers the IDs
    from cmd_env.envs.core import PRIVILEGED_SPEC, SENSOR_SPEC

    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        u = env.unwrapped
        cfg = u.config
        core = u.core
        task_cls = type(core.task)
        spec = list(SENSOR_SPEC) + list(task_cls.obs_spec)
        if cfg.privileged:
            spec += list(PRIVILEGED_SPEC)
        cs = getattr(u, "constraint_spec", None)
        if cs is not None and hasattr(cs, "bounds"):
            constraint = {k: float(v) for k, v in cs.bounds().items()}
        else:
            c = cfg.constraints
            constraint = {"theta_p": c.theta_bar_p, "v_x_dot": c.w_bar_1, "phi_ddot": c.w_bar_2,
                          "tau": float(core.tau_max)}
        return dict(
            env_id=env_id, task=task_cls.name, env_version=int(env_id.rsplit("-v", 1)[1]),
            env_kwargs=env_kwargs or {}, dt=float(cfg.dt), n_w=int(core.n_w), action_mode=cfg.action_mode,
            tau_max=float(core.tau_max), params=_params_dict(core.params), constraint_spec=constraint,
            observation=dict(names=[s[0] for s in spec], units=[s[1] for s in spec],
                             low=[float(s[2]) for s in spec], high=[float(s[3]) for s in spec],
                             privileged=bool(cfg.privileged)),
            obs_dim=len(spec), act_dim=int(core.action_dim),
        )
    finally:
        env.close()


def _params_dict(params) -> dict:
    d = {f.name: getattr(params, f.name) for f in dataclasses.fields(params) if f.init}
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


# ----------------------------------------------------------------------------- SB3 actors
def _linear_stack(modules) -> list:
    """``[(Linear, activation name), ...]`` from a flat list of torch modules."""
    import torch.nn as nn

    names = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.ELU: "elu", nn.LeakyReLU: "leaky_relu", nn.Identity: "identity"}
    out = []
    for m in modules:
        if isinstance(m, nn.Sequential):
            out += _linear_stack(list(m))
        elif isinstance(m, nn.Linear):
            out.append([m, "identity"])
        elif type(m) in names:
            if not out:
                raise ExportError(f"activation {type(m).__name__} before the first Linear layer")
            if out[-1][1] != "identity":
                raise ExportError("two activations in a row")
            out[-1][1] = names[type(m)]
        else:
            raise ExportError(f"unsupported actor module {type(m).__name__} (export supports Linear layers "
                              f"and {sorted(v for v in names.values())} activations)")
    return out


def actor_layers(policy):
    """``(layers, squash)``: the deterministic actor of an SB3 policy as ``[(Linear, act)]``;
    ``squash`` True when SB3 applies tanh + unscale (SAC/TD3)."""
    import torch.nn as nn
    from stable_baselines3.common.torch_layers import FlattenExtractor

    fe = getattr(policy, "actor", policy).features_extractor
    if not isinstance(fe, FlattenExtractor):
        raise ExportError(f"features extractor {type(fe).__name__} (export supports FlattenExtractor on a Box observation)")
    if hasattr(policy, "mlp_extractor"):  # ActorCriticPolicy (PPO, A2C)
        from stable_baselines3.common.distributions import DiagGaussianDistribution

        if not isinstance(policy.action_dist, DiagGaussianDistribution):
            raise ExportError(f"action distribution {type(policy.action_dist).__name__} (export supports DiagGaussian)")
        if policy.squash_output:
            raise ExportError("squash_output with gSDE is not supported")
        return _linear_stack([policy.mlp_extractor.policy_net, policy.action_net]), False
    actor = getattr(policy, "actor", None)
    if actor is None:
        raise ExportError(f"policy {type(policy).__name__} has no actor")
    if hasattr(actor, "latent_pi"):  # SAC
        if getattr(actor, "use_sde", False):
            raise ExportError("SAC with gSDE is not supported")
        return _linear_stack([actor.latent_pi, actor.mu]), True
    mods = list(actor.mu)  # TD3 / DDPG: mu ends with Tanh
    if not mods or not isinstance(mods[-1], nn.Tanh):
        raise ExportError("TD3 actor without a final Tanh")
    return _linear_stack(mods[:-1]), True


def _norm_dict(vecnormalize):
    if vecnormalize is None:
        return None
    if not getattr(vecnormalize, "norm_obs", True):
        return None
    rms = vecnormalize.obs_rms
    return dict(mean=np.asarray(rms.mean, float).tolist(), var=np.asarray(rms.var, float).tolist(),
                epsilon=float(vecnormalize.epsilon), clip_obs=float(vecnormalize.clip_obs))


def _onnx_bytes(layers, squash, low, high, norm, obs_dim) -> bytes:
    import torch
    import torch.nn as nn

    class Actor(nn.Module):
        def __init__(self):
            super().__init__()
            self.lin = nn.ModuleList([m for m, _ in layers])
            self.acts = [a for _, a in layers]
            if norm is not None:
                self.register_buffer("mean", torch.tensor(norm["mean"], dtype=torch.float32))
                self.register_buffer("std", torch.sqrt(torch.tensor(norm["var"], dtype=torch.float32) + norm["epsilon"]))
            self.register_buffer("low", torch.tensor(low, dtype=torch.float32))
            self.register_buffer("high", torch.tensor(high, dtype=torch.float32))

        def forward(self, obs):
            x = obs
            if norm is not None:
                x = torch.clamp((x - self.mean) / self.std, -norm["clip_obs"], norm["clip_obs"])
            for lin, a in zip(self.lin, self.acts):
                x = lin(x)
                if a == "tanh":
                    x = torch.tanh(x)
                elif a == "relu":
                    x = torch.relu(x)
                elif a == "elu":
                    x = torch.nn.functional.elu(x)
                elif a == "leaky_relu":
                    x = torch.nn.functional.leaky_relu(x, 0.01)
            if squash:
                return self.low + 0.5 * (torch.tanh(x) + 1.0) * (self.high - self.low)
            return torch.max(torch.min(x, self.high), self.low)

    model = Actor().eval()
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(model, (torch.zeros(1, obs_dim),), buf, dynamo=False, input_names=["obs"],
                          output_names=["action"], dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                          opset_version=ONNX_OPSET)
    return buf.getvalue()


def export_sb3(model, env_id: str, out, vecnormalize=None, env_kwargs: dict | None = None,
               source: dict | None = None) -> Path:
    """Write the bundle of SB3 algorithm ``model`` (trained on ``env_id``) to directory ``out``
    (``source``: provenance of the model, stored as the metadata's ``source``)."""
    desc = _env_description(env_id, env_kwargs)
    if desc["action_mode"] != "torque":
        raise ExportError(f"env action_mode={desc['action_mode']!r}: only action_mode='torque' is exported")
    policy = model.policy
    obs_space, act_space = policy.observation_space, policy.action_space
    if obs_space.shape != (desc["obs_dim"],):
        raise ExportError(f"policy observation shape {obs_space.shape} != env {env_id} ({desc['obs_dim']},)")
    if act_space.shape != (desc["act_dim"],):
        raise ExportError(f"policy action shape {act_space.shape} != env {env_id} ({desc['act_dim']},)")
    layers, squash = actor_layers(policy)
    low, high = act_space.low.astype(float).tolist(), act_space.high.astype(float).tolist()
    norm = _norm_dict(vecnormalize)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for i, (lin, _) in enumerate(layers):
        arrays[f"W{i}"] = lin.weight.detach().cpu().numpy().astype(np.float32)
        arrays[f"b{i}"] = lin.bias.detach().cpu().numpy().astype(np.float32)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(out / "weights.npz", buf.getvalue())
    write_atomic(out / "policy.onnx", _onnx_bytes(layers, squash, low, high, norm, desc["obs_dim"]))
    obs = dict(desc["observation"], normalization=norm)
    meta = _base_meta("mlp", desc)
    meta.update(
        observation=obs,
        action=dict(mode="torque", low=low, high=high, squash=squash, tau_max=desc["tau_max"],
                    meaning="normalised wheel torques; tau = action * tau_max [N m]"),
        network=dict(weights="weights.npz", onnx="policy.onnx", onnx_opset=ONNX_OPSET,
                     activations=[a for _, a in layers], sizes=[int(l.out_features) for l, _ in layers],
                     algorithm=type(model).__name__),
    )
    if source is not None:
        meta["source"] = source
    write_atomic(out / "metadata.json", json.dumps(meta, indent=2) + "\n")
    return out


def _base_meta(kind: str, desc: dict) -> dict:
    return dict(format=BUNDLE_FORMAT, kind=kind, env_id=desc["env_id"], task=desc["task"],
                env_version=desc["env_version"], env_kwargs=desc["env_kwargs"], dt=desc["dt"], n_w=desc["n_w"],
                params=desc["params"], constraint_spec=desc["constraint_spec"], commit=git_commit())


def export_controller(kind: str, task: str, out, dt: float, preset: str = "paper", overrides=None,
                      velocity_overrides=None, feedforward: str = "nonlinear") -> Path:
    """Write the bundle of a model-based controller (``kind`` "backstepping" or "lqr") for
    ``task`` at control period ``dt`` to ``out``."""
    from baselines.config import load_gains
    from cmd_env.envs.registration import NAMESPACE, TASKS, VERSION

    if kind not in CONTROLLER_FOR_TASK:
        raise ParameterError("controller", kind, f"one of {sorted(CONTROLLER_FOR_TASK)}")
    if task not in CONTROLLER_FOR_TASK[kind]:
        raise ParameterError("task", task, f"one of {sorted(CONTROLLER_FOR_TASK[kind])} for {kind}")
    name = CONTROLLER_FOR_TASK[kind][task]
    env_id = f"{NAMESPACE}/{task}-v{VERSION}"
    desc = _env_description(env_id, {"dt": float(dt), "params": preset})
    ov = dict(_kv(overrides))
    vov = dict(_kv(velocity_overrides))
    ctrl = {"name": name, "kind": kind}
    if name == "position":
        ctrl["gains"] = dataclasses.asdict(load_gains("position", ov))
        ctrl["velocity_gains"] = dataclasses.asdict(load_gains("inertial_velocity", dict(vov, dt=float(dt))))
    else:
        ctrl["gains"] = dataclasses.asdict(load_gains(name, dict(ov, dt=float(dt))))
    if kind == "lqr":
        from baselines.lqr import LQRController
        from cmd_env.model import CMDParams

        c = LQRController(CMDParams.preset(preset), load_gains("lqr", dict(ov, dt=float(dt))), feedforward=feedforward)
        ctrl["K"] = c.K.tolist()
        ctrl["feedforward"] = feedforward
    meta = _base_meta(kind, desc)
    ref_units = ["m", "m", "rad"] if task == "Balance" else [s[1] for s in TASKS[task].obs_spec[:3]]
    # the env's observation, as for MLP bundles (the runtime decodes it like the harness does)
    meta.update(controller=ctrl, observation=dict(desc["observation"], layout="env", normalization=None,
                                                  reference_units=ref_units),
                action=dict(mode="torque_si", tau_max=desc["tau_max"], meaning="wheel torques [N m]"))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "metadata.json", json.dumps(meta, indent=2) + "\n")
    return out


def export_run(run_dir, out, which: str = "final") -> Path:
    """Export the model of a ``cmd-bench train`` run (``<run_dir>/<which>/model.zip`` and its
    ``vecnormalize.pkl``; algorithm, env ID and env kwargs from ``config.yml``) to ``out``."""
    import pickle

    from agents.checkpoint import read_run_config

    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    if cfg.get("residual"):
        raise ExportError(f"{run_dir} is a residual run (base + network): residual bundles are not exported yet")
    if cfg.get("safety"):
        raise ExportError(f"{run_dir} was trained and is evaluated behind the safety layer (--safety "
                          f"{cfg['safety']}): a bundle would run the bare network, not the entry; bundles with "
                          "the layer are not exported yet")
    src = run_dir / which
    if not (src / "model.zip").is_file() and (run_dir / "checkpoints" / which / "model.zip").is_file():
        src = run_dir / "checkpoints" / which
    if not (src / "model.zip").is_file():
        raise ParameterError("--which", which, f"'final' or a checkpoint of {run_dir} (with model.zip)")
    vn = None
    if (src / "vecnormalize.pkl").is_file():
        with open(src / "vecnormalize.pkl", "rb") as f:
            vn = pickle.load(f)
    model = load_sb3(src / "model.zip", cfg["algo"])
    source = dict(kind="cmd-bench train", run_dir=run_dir.name, which=which, algo=cfg["algo"], seed=cfg.get("seed"),
                  timesteps=int(model.num_timesteps), conf_file=cfg.get("conf_file"), train_commit=cfg.get("commit"))
    return export_sb3(model, cfg["env_id"], out, vn, env_kwargs=cfg.get("env_kwargs") or None, source=source)


def _kv(items):
    if not items:
        return []
    if isinstance(items, dict):
        return list(items.items())
    out = []
    for it in items:
        k, sep, v = str(it).partition("=")
        if not sep:
            raise ParameterError("--set", it, "KEY=VALUE")
        out.append((k.strip(), None if v.strip().lower() in ("null", "none") else float(v)))
    return out


def load_sb3(path, algo: str):
    import stable_baselines3 as sb3

    algos = {"ppo": sb3.PPO, "a2c": sb3.A2C, "sac": sb3.SAC, "td3": sb3.TD3}
    if algo not in algos:
        raise ParameterError("--algo", algo, f"one of {sorted(algos)}")
    if not Path(path).is_file():
        raise ParameterError("--model", str(path), "an existing SB3 .zip file")
    return algos[algo].load(path, device="cpu")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="cmd-bench export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("sb3", help="export an SB3 policy (.zip) or a `cmd-bench train` run")
    a.add_argument("--run", help="a `cmd-bench train` run directory: its final model, VecNormalize "
                                 "statistics, algorithm, env ID and env kwargs (instead of the next flags)")
    a.add_argument("--which", default="final", help="with --run: 'final' (default) or a checkpoint directory name")
    a.add_argument("--model")
    a.add_argument("--algo", default="ppo")
    a.add_argument("--env-id")
    a.add_argument("--vecnormalize", help="VecNormalize statistics (.pkl) saved with the model")
    a.add_argument("--out", required=True)
    c = sub.add_parser("controller", help="export a model-based controller's configuration")
    c.add_argument("--controller", required=True, choices=sorted(CONTROLLER_FOR_TASK))
    c.add_argument("--task", default="BodyVelocity")
    c.add_argument("--dt", type=float, default=0.005)
    c.add_argument("--preset", default="paper", choices=["paper", "prototype"])
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="gain override")
    c.add_argument("--set-velocity", action="append", default=[], metavar="KEY=VALUE")
    c.add_argument("--out", required=True)
    ns = ap.parse_args(argv)
    if ns.what == "sb3":
        if ns.run:
            out = export_run(ns.run, ns.out, ns.which)
        else:
            if not ns.model or not ns.env_id:
                raise ParameterError("--model/--env-id", None, "both (or --run RUN_DIR)")
            model = load_sb3(ns.model, ns.algo)
            vn = None
            if ns.vecnormalize:
                import pickle

                with open(ns.vecnormalize, "rb") as f:
                    vn = pickle.load(f)
            out = export_sb3(model, ns.env_id, ns.out, vn)
    else:
        out = export_controller(ns.controller, ns.task, ns.out, ns.dt, ns.preset, ns.set, ns.set_velocity)
    print(f"bundle written to {out}")
    return 0


# ----------------------------------------------------------------------------- distilled policies
def distill_controller(env_id: str = "cmd_env/BodyVelocity-v0", dt: float = 0.005, preset: str = "paper",
                       n_samples: int = 60000, steps: int = 3000, seed: int = 0, net_arch=(64, 64),
                       ranges: dict | None = None):
    """A PPO ``MlpPolicy`` whose actor is **behaviour-cloned from the LQR baseline** -- not
    trained by RL. For exercising the RL export and hardware path with a network that balances.

    Samples states near upright (uniform in ``ranges``: ``theta_p``, ``theta_p_dot``, ``v``,
    ``phi_dot``, ``ref``) and references, builds the env's observation of each (the runtime's
    observation builder, i.e. the task's kernel), labels it with the LQR controller's torque
    ``/ tau_max`` (clipped to [-1, 1]) and fits the actor mean by least squares (Adam,
    ``steps`` mini-batches of 1024). Returns ``(model, rms_error)`` (rms error of the fit on the
    samples, in normalised action units).
    """
    import torch
    from stable_baselines3 import PPO

    import gymnasium as gym

    from baselines.config import load_gains
    from baselines.lqr import LQRController
    from cmd_env.hardware.runtime import _EnvObservation
    from cmd_env.model import CMDParams

    r = dict(theta_p=0.15, theta_p_dot=1.5, v_x=0.5, v_y=0.6, phi_dot=1.2, ref=(0.3, 0.4, 0.6))
    r.update(ranges or {})
    desc = _env_description(env_id, {"dt": float(dt), "params": preset})
    if desc["task"] != "BodyVelocity":
        raise ParameterError("env_id", env_id, "a BodyVelocity env (the LQR baseline tracks body velocities)")
    build = _EnvObservation(dict(task=desc["task"], observation=desc["observation"]))
    params = CMDParams.preset(preset)
    ctrl = LQRController(params, load_gains("lqr", {"dt": float(dt)}))
    rng = np.random.default_rng(seed)
    n_ref = 64
    refs = rng.uniform(-1, 1, (n_ref, 3)) * np.asarray(r["ref"])
    refs[0] = 0.0
    X = np.empty((n_samples, desc["obs_dim"]), np.float32)
    Y = np.empty((n_samples, desc["n_w"]), np.float32)
    per = -(-n_samples // n_ref)
    i = 0
    for ref in refs:
        ctrl.set_reference(ref)
        for _ in range(min(per, n_samples - i)):
            th = rng.uniform(-1, 1) * r["theta_p"] + ctrl.xi_ref[0]
            v = np.array([ref[0] + rng.uniform(-1, 1) * r["v_x"], ref[1] + rng.uniform(-1, 1) * r["v_y"],
                          ref[2] + rng.uniform(-1, 1) * r["phi_dot"], rng.uniform(-1, 1) * r["theta_p_dot"]])
            p = np.array([0.0, 0.0, 0.0, th])
            X[i] = build(p, v, ref)
            Y[i] = np.clip(np.asarray(ctrl.control(np.r_[p, v]), float) / params.tau_max, -1, 1)
            i += 1
    env = gym.make(env_id, dt=float(dt), params=preset)
    model = PPO("MlpPolicy", env, policy_kwargs=dict(net_arch=list(net_arch)), seed=seed, device="cpu")
    env.close()
    pol = model.policy
    net = torch.nn.Sequential(pol.mlp_extractor.policy_net, pol.action_net)
    opt = torch.optim.Adam(net.parameters(), lr=2e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y)
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        idx = torch.randint(0, n_samples, (1024,), generator=g)
        loss = torch.mean((net(Xt[idx]) - Yt[idx]) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        rms = float(torch.sqrt(torch.mean((net(Xt).clamp(-1, 1) - Yt) ** 2)))
    return model, rms
