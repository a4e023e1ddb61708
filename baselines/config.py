"""Gains of the baseline controllers: dataclasses, YAML defaults, ``key=value`` overrides.

Defaults live in ``configs/baselines/<controller>.yaml`` (``gains:`` mapping) and are the
author's published values (see docs/baselines.md for the source and the sign mapping of K_r).
The dataclass defaults below are the same numbers; a test checks that the YAML files and the
dataclasses agree.

The YAML is required: :func:`load_gains` raises :class:`MissingConfigError` (a
``FileNotFoundError``) naming the path when it is absent -- e.g. ``CMD_BENCH_CONFIGS`` points at
a directory without ``baselines/`` -- rather than silently using the code defaults; pass
``use_yaml=False`` to build from the dataclass defaults on purpose. A YAML that is not a mapping
with a ``gains:`` mapping of numbers raises :class:`ConfigError` (a ``ValueError``) naming the
file and the field.

Overrides: ``load_gains("body_velocity", ["K_v=5", "theta_bar_p=0.6"])`` or a dict.

Control period of the backstepping controllers: the inner pitch loop (76) is a PD loop on the
exactly linearised ``theta_p_ddot = w_3``, sampled with a zero-order hold. Its discrete poles
solve ``z^2 - (2 - K_thdp dt - K_thp dt^2/2) z + 1 - K_thdp dt + K_thp dt^2/2 = 0``, which is
unstable for ``K_thdp dt >= 2`` (Jury), and the continuous-time Lyapunov argument of section V
needs the sampled loop to be close to the continuous one. We require

    dt * K_thdp <= 0.5   and   dt * sqrt(K_thp) <= 0.5        (DT_INNER_BOUND = 0.5)

(a factor 4 inside the Jury limit; with the defaults K_thp = 1000, K_thdp = 60: dt <= 8.3 ms,
the equivalent continuous poles then stay within ~50 % of ``s^2 + K_thdp s + K_thp = 0``).
A violation raises ParameterError naming ``dt`` and the allowed range.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import ClassVar

from cmd_env.errors import CMDError, ParameterError


class ConfigError(CMDError, ValueError):
    """A malformed baseline YAML; the message names the file and the field."""

    def __init__(self, path, field: str, problem: str):
        self.path, self.field = Path(path), field
        super().__init__(f"{path}: {field}: {problem}")


class MissingConfigError(CMDError, FileNotFoundError):
    """A baseline YAML that does not exist (the message names the path and the way out)."""


def _closest(key, names):
    m = difflib.get_close_matches(key, list(names), n=1)
    return f"did you mean {m[0]!r}?" if m else ""


@dataclass(frozen=True)
class _Gains:
    def __post_init__(self):
        for f in fields(self):
            val = getattr(self, f.name)
            if f.name in ("tau_bar",) and val is None:
                continue
            try:
                fv = float(val)
            except (TypeError, ValueError):
                raise ParameterError(f.name, val, "a real number") from None
            if not math.isfinite(fv):
                raise ParameterError(f.name, val, "finite")
            object.__setattr__(self, f.name, fv)
        for name in self._positive:
            if not getattr(self, name) > 0:
                raise ParameterError(name, getattr(self, name), "> 0")
        for name in self._nonnegative:
            if not getattr(self, name) >= 0:
                raise ParameterError(name, getattr(self, name), ">= 0")
        if "theta_bar_p" in {f.name for f in fields(self)} and not self.theta_bar_p < math.pi / 2:
            raise ParameterError("theta_bar_p", self.theta_bar_p, "in (0, pi/2) [rad]")
        if "theta_ss_frac" in {f.name for f in fields(self)} and not 0 < self.theta_ss_frac < 1:
            raise ParameterError("theta_ss_frac", self.theta_ss_frac, "in (0, 1)")
        if all(n in {f.name for f in fields(self)} for n in _INNER):
            _check_dt_inner(self)

    _positive: ClassVar[tuple] = ()
    _nonnegative: ClassVar[tuple] = ()

    def replace(self, **kw):
        names = {f.name for f in fields(self)}
        for k in kw:
            if k not in names:
                raise ParameterError(k, kw[k], f"a gain of {type(self).__name__}", _closest(k, names))
        return dataclasses.replace(self, **kw)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


_INNER = ("K_thp", "K_thdp", "dt")
#: bound on dt * K_thdp and dt * sqrt(K_thp) (module docstring)
DT_INNER_BOUND = 0.5


def _check_dt_inner(g):
    """ParameterError unless ``dt K_thdp <= DT_INNER_BOUND`` and ``dt sqrt(K_thp) <= DT_INNER_BOUND``."""
    dt_max = DT_INNER_BOUND / max(g.K_thdp, math.sqrt(g.K_thp))
    if not g.dt <= dt_max:
        raise ParameterError(
            "dt", g.dt,
            f"(0, {dt_max:.4g}] s for K_thp = {g.K_thp:g}, K_thdp = {g.K_thdp:g} "
            f"(dt * K_thdp <= {DT_INNER_BOUND:g} and dt * sqrt(K_thp) <= {DT_INNER_BOUND:g}; "
            f"here {g.dt * g.K_thdp:.3g} and {g.dt * math.sqrt(g.K_thp):.3g})",
            "the sampled inner pitch loop (76) must approximate the continuous one; reduce dt "
            "or the inner-loop gains",
        )


@dataclass(frozen=True)
class BodyVelocityGains(_Gains):
    """Backstepping body-velocity controller (eqs 76, 81-87). Units: SI, angles in rad."""

    K_thp: float = 1000.0  #: inner loop (76) proportional gain [1/s^2]
    K_thdp: float = 60.0  #: inner loop (76) rate gain [1/s]
    K_v: float = 4.0  #: velocity cost weight (81)
    K_phidot: float = 0.1  #: yaw-rate cost weight (81)
    K_r: float = 60.0  #: theta_pr damping (82); ours = -(author's K_r = -60), see docs
    K_w1: float = 5.0  #: w_1 damping (83)
    K_w2: float = 150.0  #: w_2 damping (84)
    theta_bar_p: float = 0.4  #: lean bound on theta_pr [rad]
    w_bar_1: float = 3.0  #: |v_x_dot| bound [m/s^2]
    w_bar_2: float = 15.0  #: |phi_ddot| bound [rad/s^2]
    K_slow: float = 20.0  #: slow-down factor exp(-K |theta_p - theta_pr|) (87) [1/rad]
    theta_ss_frac: float = 0.95  #: theta* = f^-1_vy,ss(0) is bounded to this fraction of theta_bar_p
    dt: float = 0.001  #: control period [s]
    tau_bar: float | None = None  #: wheel torque bound for the QP allocation (None: Lambda^+ u)

    _positive = ("K_thp", "K_thdp", "K_v", "K_phidot", "K_r", "K_w1", "K_w2", "theta_bar_p",
                 "w_bar_1", "w_bar_2", "dt")
    _nonnegative = ("K_slow",)


@dataclass(frozen=True)
class InertialVelocityGains(_Gains):
    """Backstepping inertial-velocity controller (eqs 76, 94-98)."""

    K_thp: float = 1000.0
    K_thdp: float = 60.0
    K_v: float = 6.0  #: inertial velocity cost weight (95)
    K_phidot: float = 0.1  #: yaw-rate cost weight (95)
    K_r: float = 150.0  #: theta_pr damping (96); ours = -(author's K_r = -150)
    K_w1: float = 50.0  #: damping of w_1 - phi_dot v_y (97)
    K_w2: float = 150.0  #: w_2 damping (98)
    theta_bar_p: float = 0.4
    v_bar_xf: float = 2.0  #: bound on the forced acceleration |w_1 - phi_dot v_y| (94) [m/s^2]
    w_bar_2: float = 15.0
    K_slow: float = 20.0  #: (87) on the 2nd and 3rd terms of (96)
    theta_ss_frac: float = 0.95
    dt: float = 0.001
    tau_bar: float | None = None

    _positive = ("K_thp", "K_thdp", "K_v", "K_phidot", "K_r", "K_w1", "K_w2", "theta_bar_p",
                 "v_bar_xf", "w_bar_2", "dt")
    _nonnegative = ("K_slow",)


@dataclass(frozen=True)
class PositionGains(_Gains):
    """Backstepping position controller (eqs 99-103) cascaded on the inertial-velocity one."""

    K_vr: float = 80.0  #: velocity-reference damping (100, 101)
    K_p: float = 100.0  #: position cost weight (99)
    K_phidot_r: float = 200.0  #: yaw-rate-reference damping (102)
    K_phi: float = 1.0  #: heading cost weight (99)
    v_bar: float = 1.0  #: |(x_dot_r, y_dot_r)| bound [m/s]
    phidot_bar: float = 6.0  #: |phi_dot_r| bound [rad/s]
    K_slow_r: float = 20.0  #: slow-down exp(-K |x_dot_r - x_dot|) (103) [s/m]

    _positive = ("K_vr", "K_p", "K_phidot_r", "K_phi", "v_bar", "phidot_bar")
    _nonnegative = ("K_slow_r",)


@dataclass(frozen=True)
class LQRGains(_Gains):
    """LQR on the upright linearisation, states (theta_p, v_x, v_y, phi_dot, theta_p_dot)."""

    q_theta: float = 100.0
    q_vx: float = 10.0
    q_vy: float = 10.0
    q_phidot: float = 1.0
    q_thetadot: float = 1.0
    r_u1: float = 1.0  #: weight on the force along b_x [1/N^2]
    r_u2: float = 1.0  #: weight on the force along b_y [1/N^2]
    r_u3: float = 100.0  #: weight on the yaw torque [1/(N m)^2]
    theta_ref_bound: float = 0.6  #: the nonlinear feed-forward lean must lie within this [rad]
    dt: float = 0.001
    tau_bar: float | None = None

    _positive = ("q_theta", "q_vx", "q_vy", "q_phidot", "q_thetadot", "r_u1", "r_u2", "r_u3",
                 "theta_ref_bound", "dt")


GAINS = {
    "body_velocity": BodyVelocityGains,
    "inertial_velocity": InertialVelocityGains,
    "position": PositionGains,
    "lqr": LQRGains,
}


def yaml_path(name: str) -> Path:
    from cmd_env import configs_dir

    return configs_dir() / "baselines" / f"{name}.yaml"


def _parse_overrides(overrides) -> dict:
    if overrides is None:
        return {}
    if isinstance(overrides, dict):
        return dict(overrides)
    out = {}
    for item in overrides:
        if "=" not in item:
            raise ParameterError("override", item, "KEY=VALUE, e.g. K_v=5")
        k, v = item.split("=", 1)
        k = k.strip()
        v = v.strip()
        if v.lower() in ("none", "null"):
            out[k] = None
        else:
            try:
                out[k] = float(v)
            except ValueError:
                raise ParameterError(k, v, "a real number (or none / null)", f"in override {item!r}") from None
    return out


def load_gains(name: str, overrides=None, use_yaml: bool = True):
    """Gains of controller ``name`` from its YAML (if present), then ``overrides``."""
    if name not in GAINS:
        raise ParameterError("controller", name, f"one of {sorted(GAINS)}", _closest(name, GAINS))
    cls = GAINS[name]
    names = {f.name for f in fields(cls)}
    data = read_gains_yaml(name) if use_yaml else {}
    path = yaml_path(name)
    for k in data:
        if k not in names:
            hint = _closest(k, names)
            raise ConfigError(path, f"gains.{k}", f"not a gain of {cls.__name__}"
                              + (f" ({hint})" if hint else ""))
    try:
        cls(**data)  # the YAML alone must be valid: an error there names the file
    except ParameterError as exc:
        raise ConfigError(path, f"gains.{exc.field}", str(exc)) from None
    data.update(_parse_overrides(overrides))
    for k in data:
        if k not in names:
            raise ParameterError(f"{name}.{k}", data[k], f"a gain of {cls.__name__}", _closest(k, names))
    return cls(**data)


def read_gains_yaml(name: str) -> dict:
    """The ``gains:`` mapping of ``configs/baselines/<name>.yaml``, checked for shape.

    Raises :class:`MissingConfigError` if the file is absent and :class:`ConfigError` (naming
    the file and the field) if it is not YAML, not a mapping, has no ``gains:`` mapping, or a
    gain that is not a number (or ``null`` where allowed).
    """
    import yaml

    path = yaml_path(name)
    if not path.is_file():
        raise MissingConfigError(
            f"baseline config {path} not found (the gains of {name!r} come from it; check "
            "CMD_BENCH_CONFIGS / CMD_BENCH_ROOT, or call load_gains(..., use_yaml=False) for "
            "the code defaults)"
        )
    try:
        with open(path) as f:
            doc = yaml.safe_load(f)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}" if where is not None else ""
        raise ConfigError(path, "(file)", f"not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise ConfigError(path, "(top level)",
                          f"must be a mapping with a 'gains:' mapping, got a {type(doc).__name__}")
    gains = doc.get("gains", {})
    if gains is None:
        gains = {}
    if not isinstance(gains, dict):
        raise ConfigError(path, "gains", f"must be a mapping 'name: value', got a "
                          f"{type(gains).__name__} ({gains!r})")
    for k, v in gains.items():
        if not isinstance(k, str):
            raise ConfigError(path, f"gains.{k!r}", "gain names must be strings")
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ConfigError(path, f"gains.{k}", f"must be a number, got {v!r}")
    return dict(gains)
