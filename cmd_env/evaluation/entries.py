"""Leaderboard entries: anything behind the ``Policy`` protocol, with its declared control period.

:func:`baseline_policy` builds the paper's backstepping controllers and the LQR as entries that
read **the env's own observation** -- the sensor channels (pitch, pitch rate, wheel-odometry
body velocities, yaw rate) and the task's reference and error entries, never the privileged
state -- and return **the env's action** (``action_mode="torque"``: ``a = tau / tau_max`` with
the env's torque limit). They configure themselves from the env: its control period (the
controllers integrate their internal states at ``env.dt``; periods the inner loop cannot run at
are refused by the gains' validation) and its constraint spec (the controllers' barrier bounds
``theta_bar_p``, ``w_bar_1`` / ``v_bar_xf``, ``w_bar_2`` are the env's bounds on
``|theta_p|``, ``|v_x_dot|`` (forced acceleration where the env's accel mode is "forced") and
``|phi_ddot|``; torques are ``Lambda^+ u`` as in the paper, saturated by the env at its limit). The observation is decoded by the names of the env's observation table, so a
layout the decoder does not know is a :class:`~cmd_env.errors.StateShapeError`, never a
silent misread.

What each task's baseline reconstructs from the observation (pose quantities are the env's
dead-reckoned ones):

=================  ====================================================================
task               state handed to the controller
=================  ====================================================================
BodyVelocity       (theta_p, v_x, v_y, phi_dot, theta_p_dot); reference v_x/v_y/phi_dot_ref
InertialVelocity   + phi = atan2(sin_phi, cos_phi); reference x/y/phi_dot_ref
Position           + phi = phi_ref - e_phi, (x, y) = ref - R(phi) e_body; reference x/y/phi_ref
Balance            + phi = -e_phi, (x, y) = -R(phi) e_body; reference: the start pose
=================  ====================================================================

``"mpc"`` (every task): the constrained nonlinear MPC of :mod:`baselines.mpc` with the
configuration of ``configs/baselines/mpc.yaml`` (overrides: its dotted keys, e.g.
``horizon=30``; ``period`` = its control period, the YAML's ``dt``, 20 ms). Its bounds are the
env's constraint spec (``theta_p``, ``v_x_dot`` with the spec's ``accel_mode``, ``phi_ddot``,
``tau``; MuJoCo's ``roll`` and ``lift_off`` are not in its model and not constrained; an
override of one of the four may tighten it, never loosen it: ``ParameterError``) and its
internal model the analytic one (:func:`nominal_params`), also on MuJoCo. It solves once per
control period and holds the torque (zero-order hold) over the env steps in between
(:class:`HeldPolicy`): the MPC entry runs in an env at 10 ms (the suites' 10 ms scoring grid
needs an env period dividing it) and acts every second step. It reports its compute per
episode (:meth:`HeldPolicy.episode_stats`): solver iterations, fallbacks and slack steps
(deterministic, into ``result.json``) and wall-clock solve times (into the untracked
``timings.json``).

Kinds: ``"backstepping"`` (BodyVelocity: :class:`~baselines.backstepping.BodyVelocityController`;
InertialVelocity: the inertial-velocity controller; Position and Balance: the position
controller holding the reference pose) and ``"lqr"`` (BodyVelocity and Balance with a zero
velocity reference; InertialVelocity with the inertial reference rotated into the body frame).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.policy import ControllerPolicy
from cmd_env.errors import ParameterError, StateShapeError

KINDS = ("backstepping", "lqr", "mpc")
SUPPORTED = {
    "backstepping": ("Balance", "BodyVelocity", "InertialVelocity", "Position"),
    "lqr": ("Balance", "BodyVelocity", "InertialVelocity"),
    "mpc": ("Balance", "BodyVelocity", "InertialVelocity", "Position"),
}
#: the MPC's task names (baselines.mpc.TASKS) of the envs' tasks
MPC_TASKS = {"BodyVelocity": "body_velocity", "InertialVelocity": "inertial_velocity", "Position": "position",
             "Balance": "balance"}
SENSORS = ("theta_p", "theta_p_dot", "v_x", "v_y", "phi_dot")


def task_name(env) -> str:
    return env.unwrapped.core.task.name


def observation_names(env) -> tuple:
    return tuple(s[0] for s in env.unwrapped.core.obs_spec)


def constraint_bounds(env) -> dict:
    """The env's constraint bounds by name (its constraint spec)."""
    return dict(env.unwrapped.constraint_spec.bounds())


def nominal_params(env_params):
    """The controller's model of an env's plant: the named preset (``"paper"`` unless the env's
    ``params`` names another); field overrides in a ``{"preset": ..., field: value}`` dict are
    the *plant's* deviation from it (model mismatch, robustness suite), unknown to the
    controller. A ``CMDParams`` instance is used as it is."""
    from cmd_env.model import CMDParams

    if isinstance(env_params, CMDParams):
        return env_params
    if isinstance(env_params, str):
        return CMDParams.preset(env_params)
    if isinstance(env_params, dict):
        return CMDParams.preset(env_params.get("preset", "paper"))
    return CMDParams.paper()


def env_dt(env) -> float:
    return float(env.unwrapped.config.dt)


class ObservationDecoder:
    """``obs -> (state8, reference)`` for one task's observation layout, by name."""

    def __init__(self, task: str, names: tuple):
        self.task = task
        self.names = tuple(names)
        self.n = len(self.names)
        need = list(SENSORS) + {
            "BodyVelocity": ["v_x_ref", "v_y_ref", "phi_dot_ref"],
            "InertialVelocity": ["x_dot_ref", "y_dot_ref", "phi_dot_ref", "sin_phi", "cos_phi"],
            "Position": ["x_ref", "y_ref", "phi_ref", "e_x_body", "e_y_body", "e_phi"],
            "Balance": ["e_x_body", "e_y_body", "e_phi"],
        }.get(task, [])
        if task not in ("BodyVelocity", "InertialVelocity", "Position", "Balance"):
            raise ParameterError("task", task, "Balance, BodyVelocity, InertialVelocity or Position "
                                 "(the paper's controllers have no law for this task)")
        missing = [k for k in need if k not in self.names]
        if missing:
            raise StateShapeError(f"{task} observation lacks {missing}: the decoder needs the env's own layout "
                                  f"(got entries {list(self.names)})")
        self.ix = {k: self.names.index(k) for k in need}

    def __call__(self, obs):
        o = np.asarray(obs, dtype=float)
        if o.shape != (self.n,):
            raise StateShapeError(f"observation must have shape ({self.n},) ({self.task} layout {list(self.names)}); "
                                  f"got {o.shape}")
        g = lambda k: float(o[self.ix[k]])  # noqa: E731
        th, dth, vx, vy, dphi = (g(k) for k in SENSORS)
        x = y = phi = 0.0
        if self.task == "BodyVelocity":
            ref = (g("v_x_ref"), g("v_y_ref"), g("phi_dot_ref"))
        elif self.task == "InertialVelocity":
            phi = math.atan2(g("sin_phi"), g("cos_phi"))
            ref = (g("x_dot_ref"), g("y_dot_ref"), g("phi_dot_ref"))
        else:
            if self.task == "Position":
                ref = (g("x_ref"), g("y_ref"), g("phi_ref"))
            else:
                ref = (0.0, 0.0, 0.0)
            phi = ref[2] - g("e_phi")
            ex, ey = g("e_x_body"), g("e_y_body")
            c, s = math.cos(phi), math.sin(phi)
            x = ref[0] - (c * ex - s * ey)
            y = ref[1] - (s * ex + c * ey)
        return np.array([x, y, phi, th, vx, vy, dphi, dth]), ref


class _RotatedReference:
    """LQR on InertialVelocity: the inertial reference rotated into the body frame."""

    def __init__(self, decoder):
        self.decoder = decoder

    def __call__(self, obs):
        state, (xd, yd, w) = self.decoder(obs)
        from cmd_env.model.kinematics import inertial_to_body

        bx, by = inertial_to_body(state[2], xd, yd)
        return state, (float(bx), float(by), w)


class _ZeroVelocity:
    def __init__(self, decoder):
        self.decoder = decoder

    def __call__(self, obs):
        state, _ = self.decoder(obs)
        return state, (0.0, 0.0, 0.0)


def _layout(kind: str, task: str, decoder):
    """``obs -> (state8, reference)`` for a controller of ``kind`` on ``task``: the decoder as it
    is, except LQR (a body-velocity law) on InertialVelocity (reference rotated into B) and on
    Balance (zero velocity reference)."""
    if kind == "lqr" and task == "InertialVelocity":
        return _RotatedReference(decoder)
    if kind == "lqr" and task == "Balance":
        return _ZeroVelocity(decoder)
    return decoder


class HeldPolicy:
    """A policy acting every ``hold``-th env step, its action held in between (zero-order hold).

    A controller with period ``hold * env_dt`` in an env stepping at ``env_dt``: ``predict`` on
    the steps ``0, hold, 2 hold, ...`` of an episode (counted from ``reset()`` /
    ``episode_start``) calls ``inner.predict`` with that step's observation and returns the
    same action until the next one. ``dt`` is the controller's period. Single env only (1-D
    observations). Times each inner call (wall clock, :func:`time.perf_counter`) and, through
    :meth:`episode_stats`, reports the controller's solver counts (``diagnostics``)."""

    def __init__(self, inner, hold: int):
        if int(hold) != hold or hold < 1:
            raise ParameterError("hold", hold, "an integer >= 1 (env steps per control period)")
        self.inner = inner
        self.hold = int(hold)
        self._k = 0
        self._action = None
        self._solve_s: list[float] = []

    @property
    def dt(self) -> float:
        return self.inner.dt

    def reset(self) -> None:
        self.inner.reset()
        self._k = 0
        self._action = None
        self._solve_s = []

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        import time

        obs = np.asarray(observation, dtype=float)
        if obs.ndim != 1:
            raise StateShapeError(f"{type(self).__name__} acts on one env: observation must be 1-D; got {obs.shape}")
        start = episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])
        if start:
            self._k = 0
            self._solve_s = []
        if self._k % self.hold == 0 or self._action is None:
            t0 = time.perf_counter()
            a, _ = self.inner.predict(obs, episode_start=np.array([start]), deterministic=deterministic)
            self._solve_s.append(time.perf_counter() - t0)
            self._action = np.asarray(a, dtype=float)
        self._k += 1
        return self._action.copy(), None

    def episode_stats(self):
        """``(counts, timings)`` of the episode so far. ``counts`` (deterministic: same inputs,
        same values; into result.json): ``solves``, ``iterations`` (solver iterations, all
        attempts), ``iterations_per_solve``, ``fallbacks``, ``cold_retries``,
        ``solver_not_converged``, ``slack_steps``, ``max_slack_*``. ``timings`` (wall clock,
        machine- and load-dependent; into the untracked timings.json): ``solve_ms_median``,
        ``solve_ms_p99``, ``solve_ms_max`` over the episode's control steps (the decode of the
        observation and the solve), ``period_ms``, ``load_1min`` (the machine's 1-minute load
        average at the end of the episode: timings under load are not comparable)."""
        import os

        d = dict(getattr(self.inner.controller, "diagnostics", {}) or {})
        n = int(d.pop("steps", len(self._solve_s)))
        counts = {"solves": n, **d}
        counts["iterations_per_solve"] = float(d.get("iterations", 0)) / n if n else None
        ms = np.asarray(self._solve_s, dtype=float) * 1e3
        timings = {"period_ms": float(self.dt) * 1e3, "solves": len(ms),
                   "solve_ms_median": float(np.median(ms)) if len(ms) else None,
                   "solve_ms_p99": float(np.percentile(ms, 99)) if len(ms) else None,
                   "solve_ms_max": float(ms.max()) if len(ms) else None,
                   "load_1min": float(os.getloadavg()[0]) if hasattr(os, "getloadavg") else None}
        return counts, timings


#: the MPC config keys that are constraint bounds (the env's spec sets them; an override may tighten)
_MPC_BOUNDS = ("theta_p", "v_x_dot", "phi_ddot", "tau")


def _mpc_policy(env, task: str, P, decoder, tau_lim: float, overrides: dict) -> HeldPolicy:
    """The ``"mpc"`` kind of :func:`baseline_policy` (module doc)."""
    from baselines.mpc import MPCController, load_config

    ov = dict(overrides)
    if "period" in ov:
        ov["dt"] = ov.pop("period")
    cfg = load_config(ov)
    spec = env.unwrapped.constraint_spec
    cfg = cfg.with_spec(spec).replace(accel_mode=spec.accel_mode)
    # an explicit bound override may tighten the env's spec (e.g. tau=0.25: the MPC held to a
    # quarter of the torque limit), never loosen it: every entry is scored against the same spec
    tight = {}
    for key in _MPC_BOUNDS:
        if key in ov and ov[key] is not None:
            bound = float(getattr(spec, key))
            if not (0 < float(ov[key]) <= bound):
                raise ParameterError(key, ov[key], f"(0, {bound:g}] (an MPC bound override may only tighten the "
                                     "env's constraint spec)")
            tight[key] = float(ov[key])
    if tight:
        cfg = cfg.replace(**tight)
    edt = env_dt(env)
    hold = int(round(cfg.dt / edt))
    if hold < 1 or abs(hold * edt - cfg.dt) > 1e-9 * cfg.dt:
        raise ParameterError("period", cfg.dt, f"a multiple of the env period {edt} s (the MPC holds its torque "
                             "over whole env steps)")
    ctrl = MPCController(P, MPC_TASKS[task], cfg)
    inner = ControllerPolicy(ctrl, obs_layout=_layout("mpc", task, decoder), action="normalized", tau_scale=tau_lim)
    pol = HeldPolicy(inner, hold)
    pol.name = "mpc"
    pol.task = task
    pol.config = {"kind": "mpc", "task": task, "dt": cfg.dt, "env_dt": edt, "horizon": cfg.horizon,
                  "solver": cfg.solver.name}
    return pol


def baseline_policy(env, kind: str, params=None, gains=None, **overrides) -> ControllerPolicy:
    """A baseline entry for ``env`` (module doc): reads ``env``'s observation, returns its action.

    ``params``: the controller's model (default :func:`nominal_params` of the env: its preset,
    so a plant with overridden fields is a model mismatch); ``gains`` / ``overrides``: gain
    overrides (``K_v=5``) on top of the YAML defaults and the env's constraint spec; for
    ``"mpc"`` dotted keys of ``configs/baselines/mpc.yaml`` (``horizon=30``, ``period=0.02``)."""
    from baselines.backstepping import BodyVelocityController, InertialVelocityController, PositionController
    from baselines.config import load_gains
    from baselines.lqr import LQRController

    if kind not in KINDS:
        raise ParameterError("kind", kind, f"one of {KINDS}")
    task = task_name(env)
    if task not in SUPPORTED[kind]:
        raise ParameterError("kind", kind, f"a baseline for {task}: "
                             f"{[k for k in KINDS if task in SUPPORTED[k]] or 'none'}")
    u = env.unwrapped
    if u.config.action_mode != "torque":
        raise ParameterError("action_mode", u.config.action_mode, "'torque' (the baselines output wheel torques)")
    P = params if params is not None else nominal_params(u.config.params)
    dt = env_dt(env)
    b = constraint_bounds(env)
    tau_lim = float(b["tau"])
    decoder = ObservationDecoder(task, observation_names(env))
    ov = dict(gains or {})
    ov.update(overrides)
    if kind == "mpc":
        return _mpc_policy(env, task, P, decoder, tau_lim, ov)
    common = {"dt": dt}  # (torques: Lambda^+ u; the env saturates at its limit and reports it)
    if kind == "lqr":
        g = load_gains("lqr", {**common, **ov})
        ctrl = LQRController(P, g)
    elif task == "BodyVelocity":
        g = load_gains("body_velocity", {**common, "theta_bar_p": b["theta_p"], "w_bar_1": b["v_x_dot"],
                                         "w_bar_2": b["phi_ddot"], **ov})
        ctrl = BodyVelocityController(P, g)
    else:
        vel = load_gains("inertial_velocity", {**common, "theta_bar_p": b["theta_p"], "v_bar_xf": b["v_x_dot"],
                                               "w_bar_2": b["phi_ddot"],
                                               **{k: v for k, v in ov.items() if not k.startswith("pos.")}})
        if task == "InertialVelocity":
            ctrl = InertialVelocityController(P, vel)
        else:
            pos = load_gains("position", {k[4:]: v for k, v in ov.items() if k.startswith("pos.")})
            ctrl = PositionController(P, pos, vel)
    pol = ControllerPolicy(ctrl, obs_layout=_layout(kind, task, decoder), action="normalized", tau_scale=tau_lim)
    pol.name = kind
    pol.task = task
    pol.config = {"kind": kind, "task": task, "dt": dt, "gains": ctrl_gains(ctrl)}
    return pol


def ctrl_gains(ctrl) -> dict:
    g = {}
    for attr in ("gains", "inner"):
        obj = getattr(ctrl, attr, None)
        if obj is None:
            continue
        if attr == "inner":
            obj = obj.gains
            g["velocity"] = obj.as_dict()
        else:
            g.update(obj.as_dict())
    return g


# ------------------------------------------------------------------ trained agents and bundles
def agent_policy(env, run_dir: str, which: str = "final", task: str | None = None):
    """Builder of an ``agent:RUN_DIR`` entry: the trained SB3 model of a ``cmd-bench train`` run
    (with its VecNormalize statistics; a residual run with its base built for ``env``).
    ``task``: the task the run was trained on; an env of another task is refused."""
    from agents.checkpoint import read_run_config
    from agents.policy import load_policy

    if task is not None and task_name(env) != task:
        raise ParameterError("task", task_name(env), f"{task} (the task {run_dir} was trained on)")
    base = None
    cfg = read_run_config(run_dir)
    want = agent_env_kwargs(cfg)
    got = env.unwrapped.config
    want.setdefault("action_mode", "torque")
    for key, ref in want.items():  # the env must speak the run's action / observation interface
        if _norm(getattr(got, key)) != _norm(ref):
            raise ParameterError(f"env {key}", getattr(got, key), f"{ref!r} (the {key} {run_dir} was trained with)")
    if cfg.get("residual"):
        base = baseline_policy(env, cfg["residual"])
    return load_policy(run_dir, which, base=base, env=env)


#: env keyword arguments of a run that define its policy's interface (what its actions and
#: observations mean); the harness builds the scenario envs with them (``Entry.env``). The
#: run's other env kwargs (reward weights, ...) are training choices and are not carried: the
#: constraint spec, the reward and the task are the suite's, the same for every entry.
AGENT_ENV_KEYS = ("action_mode", "w_scale", "u_scale", "privileged")


def agent_env_kwargs(cfg: dict) -> dict:
    """The interface keys (:data:`AGENT_ENV_KEYS`) of a run's ``env_kwargs`` (its ``config.yml``)."""
    kw = cfg.get("env_kwargs") or {}
    return {k: (list(kw[k]) if isinstance(kw[k], (list, tuple)) else kw[k]) for k in AGENT_ENV_KEYS
            if k in kw and kw[k] is not None}


def _norm(v):
    return [float(x) for x in v] if isinstance(v, (list, tuple)) else v


#: run settings that every run of one multi-run agent entry must share
_SHARED = ("algo", "env_id", "dt", "residual", "residual_scale", "cost_budget", "env_kwargs", "safety",
           "safety_rate", "safety_margin", "safety_torque_margin", "safety_penalty")


def _rel(path) -> str:
    """``path`` relative to the repository root when inside it (result files stay portable and
    deterministic), else as given."""
    from pathlib import Path

    from cmd_env import repo_root

    p = Path(path).resolve()
    try:
        return p.relative_to(repo_root().resolve()).as_posix()
    except ValueError:
        return str(path)


def agent_run_dirs(path) -> list:
    """The run directories of ``agent:PATH``: PATH itself when it is a run (``config.yml``),
    else its subdirectories that are runs (``seed<N>``, ...), ordered by seed then name."""
    from pathlib import Path

    from agents.checkpoint import read_run_config

    p = Path(path)
    if (p / "config.yml").is_file():
        return [p]
    subs = [d for d in sorted(p.iterdir()) if (d / "config.yml").is_file()] if p.is_dir() else []
    if not subs:
        raise ParameterError("--entry", f"agent:{path}", "a cmd-bench train run directory (config.yml) or a "
                             "directory of them (one per training seed)")
    return sorted(subs, key=lambda d: (int(read_run_config(d).get("seed", 0)), d.name))


def agent_entry(run_dir: str, dt: float | None = None, which: str = "final", name: str | None = None):
    """The :class:`~cmd_env.evaluation.runner.Entry` of a trained agent (its period: the run's env dt).

    ``run_dir``: one ``cmd-bench train`` run, or a directory of runs of the same configuration
    that differ only in their seed (``results/agents/ppo/BodyVelocity-v0/seed{0,1,2}``): one
    entry with one run per seed (``runs`` in the result file; the leaderboard's IQM and CIs are
    over runs x scenarios). Its name (default): the run tag ``ppo``, ``ppo-res-backstepping``,
    ``ppo-lag`` (:func:`agents.train.run_tag`), so the seeds of one configuration group into one
    leaderboard entry and different configurations never share a name."""
    from agents.checkpoint import read_run_config
    from agents.train import run_tag
    from cmd_env.evaluation.runner import Entry

    dirs = agent_run_dirs(run_dir)
    cfgs = [read_run_config(d) for d in dirs]
    first = cfgs[0]
    for d, c in zip(dirs[1:], cfgs[1:]):
        for key in _SHARED:
            if c.get(key) != first.get(key):
                raise ParameterError(f"{d}/config.yml: {key}", c.get(key),
                                     f"{first.get(key)!r} (as in {dirs[0]}: the runs of one entry differ only in seed)")
    period = dt or first.get("dt") or (first.get("env_kwargs") or {}).get("dt") or 0.01
    env_kw = agent_env_kwargs(first)
    tag = name or run_tag(first.get("algo", "agent"), first.get("residual"), first.get("cost_budget") is not None,
                          env_kw.get("action_mode"), first.get("safety"), first.get("safety_margin"),
                          first.get("safety_torque_margin"))
    task = str(first["env_id"]).split("/")[-1].split("-")[0]
    args = {"which": which, "task": task}
    runs = tuple({"run_dir": _rel(d)} for d in dirs)
    if len(runs) == 1:
        args["run_dir"], runs = runs[0]["run_dir"], ()
    return Entry(name=tag, kind="residual" if first.get("residual") else "agent", dt=float(period),
                 builder="cmd_env.evaluation.entries:agent_policy", args=args, runs=runs, env=env_kw)


def bundle_policy(env, path: str, runtime: str = "numpy"):
    """Builder of a ``bundle:DIR`` entry: an exported bundle through its robot-side runtime.

    An MLP bundle reads the env's observation as it is (the layout it was exported with). A
    controller bundle's exported controller reads the env's observation through the same decoder
    as the baselines -- as its robot-side runtime does with the observation it builds from the
    estimate (docs/hardware.md) -- and returns the env's normalised action."""
    from cmd_env.hardware.runtime import ControllerBundle, load_bundle

    b = load_bundle(path, runtime=runtime)
    if not isinstance(b, ControllerBundle):
        return b
    tau_lim = float(constraint_bounds(env)["tau"])
    dec = ObservationDecoder(task_name(env), observation_names(env))
    layout = _layout(b.meta["controller"]["kind"], task_name(env), dec)
    return ControllerPolicy(b.controller, obs_layout=layout, action="normalized", tau_scale=tau_lim)


def bundle_entry(path: str, dt: float | None = None, runtime: str = "numpy"):
    """The :class:`~cmd_env.evaluation.runner.Entry` of an exported bundle (its period: the bundle's)."""
    import json
    from pathlib import Path

    from cmd_env.evaluation.runner import Entry

    meta = json.loads((Path(path) / "metadata.json").read_text())
    return Entry(name=f"bundle-{Path(path).name}", kind="bundle", dt=float(dt or meta["dt"]),
                 builder="cmd_env.evaluation.entries:bundle_policy", args={"path": str(path), "runtime": runtime})
