"""Physical parameters of a Collinear Mecanum Drive (frozen, validated at construction).

Conventions (written down once, tested in ``tests/model/test_conventions.py``)
-----------------------------------------------------------------------------
* Inertial frame E; body frame B on the wheel axle at the platform centre, yawed by ``phi``
  about ``e_z``; ``b_x`` runs along the axle, ``b_y`` is "forward", ``b_z`` up.
* ``p = [x, y, phi, theta_p]``; pseudo-velocities ``v = [v_x, v_y, phi_dot, theta_p_dot]``
  with ``(v_x, v_y)`` the velocity of B expressed in B.
* The pendulum frame P is B rotated by ``theta_p`` about ``b_x`` (right hand), so its CoM sits at
  ``h * (0, -sin theta_p, cos theta_p)`` in B: a *positive* ``theta_p`` leans the pendulum
  towards ``-b_y`` and, with zero torque, gravity accelerates ``v_y`` negatively -- the sign of
  the ``-g sin(theta_p) / (cos(theta_p) + i)`` term of the paper's eq (78).
* Wheel ``i`` sits at ``l_i b_x``; ``theta_i`` is its rotation about ``b_x`` relative to B (not
  to the pendulum); motor torque ``tau_i`` acts on the wheel and ``-tau_i`` on the pendulum
  (paper eq 21).
* Roller axis ``r_i = Rz(alpha_i) b_x``. No slip along ``r_i`` gives the inverse kinematics
  ``theta_i_dot = -(v_x cot(alpha_i) + v_y + l_i phi_dot) / r_w``, i.e. ``theta_dot = Lambda^T v``
  with the paper's ``Lambda = -(1/r_w) [cot(alpha); 1; l]``. This is the sign that makes the
  paper's ``Lambda``, ``B_hat`` and eq (21) consistent; the printed eqs (2), (5), (8) carry the
  opposite sign on the ``r_w theta_i_dot`` term (a misprint; taken literally they contradict
  ``B = B_hat Lambda``).
* Roller rate ``Omega_i`` is positive about ``r_i``; no slip across the roller gives
  ``Omega_i_dot = v_x / (r_r sin(alpha_i))`` (the roller spin depends on ``v_x`` only).

The two presets
---------------
``prototype()``: the author's published prototype values (from the author's public code).
``paper()``: Table I of the paper, interpreted so that the paper's eq (78) is reproduced. Table I
is ambiguous: it lists both ``h_cm = 0.072`` and ``h_p = 0.0874`` and pendulum inertias
``I_pbx, I_pby, I_pbz = 0.0315, 0.0534, 0.0271`` with unclear axis labels and reference point.
The coefficients of eq (78) pin the interpretation down (see ``results/paper_checks.md``):

* ``i = (r_w (m_p + n m_w) + n I_wx / r_w) / (m_p h)`` equals the paper's 0.54 only for
  ``h = h_cm = 0.072`` (``h_p = 0.0874`` gives 0.45), so ``h = 0.072``;
* ``c = (I_px + m_p h^2) / (m_p h) - r_w i`` equals the paper's 0.20 only if the *pitch* inertia
  about the CoM is 0.0271 (the value labelled ``I_pbz``); 0.0315 about the CoM gives 0.22 and
  0.0315 about B gives 0.15. The table's x and z labels are therefore swapped:
  ``I_p = diag(0.0271, 0.0534, 0.0315)`` about the CoM in (pitch, roll, yaw) order.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from cmd_env.errors import ParameterError

FrictionModel = Literal["rayleigh", "eq23", "author"]
FRICTION_MODELS = ("rayleigh", "eq23", "author")

_POSITIVE = ("m_p", "m_w", "h", "I_wx", "I_wyz", "r_w", "r_r", "g", "tau_max")
_NONNEGATIVE = ("k_vw", "k_vr", "k_rw")


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class CMDParams:
    """Parameters of an ``n_w``-wheeled Collinear Mecanum Drive, SI units.

    Attributes:
        m_p: pendulum (body) mass [kg], wheels excluded.
        m_w: mass of one wheel [kg].
        h: height of the pendulum CoM above the wheel axle [m] (``h = 0`` is allowed only
            through ``h_zero_ok=True``; the paper's frictionless h = 0 accessibility case).
        I_p: pendulum inertia about its CoM in the pendulum frame, (pitch about b_x,
            roll about b_y, yaw about b_z) [kg m^2].
        I_wx: wheel inertia about its spin axis [kg m^2].
        I_wyz: wheel inertia about a diameter [kg m^2].
        r_w: wheel radius to the roller contact point [m].
        r_r: roller radius [m].
        l: wheel positions along b_x [m], one per wheel.
        alpha: roller axis angles about b_z [rad], one per wheel; sin and cos must be non-zero.
        k_vw: viscous friction wheel--body [N m s/rad].
        k_vr: viscous friction roller--wheel [N m s/rad] (calibratable, see README).
        k_rw: rolling friction about the wheel axis [N m s/rad].
        g: gravitational acceleration [m/s^2].
        tau_max: wheel torque limit [N m] (not in the paper; an assumption, see README).
        friction: ``"rayleigh"`` (default; dissipation function of the joint rates, so energy
            never increases), ``"eq23"`` (the paper's eqs 22-23 as printed, which add the
            roller-friction reaction on the wheel and the body a second time) or ``"author"``
            (eq 23 projected without the roller coordinates; reproduces the author's published
            trajectories). See ``cmd_env/model/derivation.py``.
        name: preset name, for provenance.
    """

    m_p: float
    m_w: float
    h: float
    I_p: tuple[float, float, float]
    I_wx: float
    I_wyz: float
    r_w: float
    r_r: float
    l: tuple[float, ...]
    alpha: tuple[float, ...]
    k_vw: float
    k_vr: float
    k_rw: float
    g: float = 9.81
    tau_max: float = 1.0
    friction: FrictionModel = "rayleigh"
    name: str = "custom"
    h_zero_ok: bool = field(default=False, repr=False)
    omniwheel_ok: bool = field(default=False, repr=False)

    # ------------------------------------------------------------------ validation
    def __post_init__(self):
        # normalise sequences to tuples of floats (so the dataclass stays hashable)
        for name in ("I_p", "l", "alpha"):
            val = getattr(self, name)
            try:
                tup = tuple(float(x) for x in np.atleast_1d(np.asarray(val, dtype=float)))
            except (TypeError, ValueError):
                raise ParameterError(name, val, "a sequence of real numbers") from None
            object.__setattr__(self, name, tup)
        for name in _POSITIVE + _NONNEGATIVE:
            val = getattr(self, name)
            try:
                fval = float(val)
            except (TypeError, ValueError):
                raise ParameterError(name, val, "a real number") from None
            object.__setattr__(self, name, fval)
        for name in _POSITIVE:
            val = getattr(self, name)
            if name == "h" and self.h_zero_ok and val == 0.0:
                continue
            if not (math.isfinite(val) and val > 0):
                raise ParameterError(name, val, "finite and > 0")
        for name in _NONNEGATIVE:
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ParameterError(name, val, "finite and >= 0")
        if len(self.I_p) != 3:
            raise ParameterError("I_p", self.I_p, "three principal inertias (pitch, roll, yaw)")
        for k, val in enumerate(self.I_p):
            if not (math.isfinite(val) and val > 0):
                raise ParameterError(f"I_p[{k}]", val, "finite and > 0")
        n = len(self.l)
        if n < 3:
            raise ParameterError("l", self.l, "n_w >= 3 wheel positions (Remark 1)")
        if len(self.alpha) != n:
            raise ParameterError(
                "alpha", self.alpha, f"one roller angle per wheel ({n} values, like l)"
            )
        for k, val in enumerate(self.l):
            if not math.isfinite(val):
                raise ParameterError(f"l[{k}]", val, "finite")
        for k, a in enumerate(self.alpha):
            if not math.isfinite(a):
                raise ParameterError(f"alpha[{k}]", a, "finite")
            if abs(math.sin(a)) < 1e-6:
                raise ParameterError(
                    f"alpha[{k}]", a, "sin(alpha) != 0 (|sin| >= 1e-6)", "a roller along b_y"
                    " gives no traction along b_x"
                )
            if abs(math.cos(a)) < 1e-6 and not self.omniwheel_ok:
                raise ParameterError(
                    f"alpha[{k}]", a, "cos(alpha) != 0 (|cos| >= 1e-6)", "an ordinary wheel"
                    " cannot move along b_x"
                )
        if self.r_r >= self.r_w:
            raise ParameterError("r_r", self.r_r, f"0 < r_r < r_w = {self.r_w}")
        if self.friction not in FRICTION_MODELS:
            raise ParameterError("friction", self.friction, f"one of {FRICTION_MODELS}")
        rank = np.linalg.matrix_rank(self.kinematic_matrix, tol=1e-9)
        if rank != 3 and not self.omniwheel_ok:
            raise ParameterError(
                "alpha/l",
                (self.alpha, self.l),
                "wheel rows of eq (8) of rank 3 (Remark 1)",
                f"rank is {rank}: choose (alpha_i, l_i) so the rows are independent",
            )

    # ------------------------------------------------------------------ presets
    @classmethod
    def prototype(cls, **changes) -> "CMDParams":
        """The author's published prototype (values from the author's public code)."""
        m_w = 0.145
        base = dict(
            m_p=3.22 - 4 * m_w,
            m_w=m_w,
            h=4 * m_w * 0.07 / (3.22 - 4 * m_w) + 0.07,
            I_p=(0.0315, 0.0534, 0.0271),
            I_wx=5.12e-5,
            I_wyz=1.1e-4,
            r_w=0.02975,
            r_r=0.0055,
            l=(-0.105, -0.063, 0.063, 0.105),
            alpha=(math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4),
            k_vw=2.33e-5,
            k_vr=1.01e-4,
            k_rw=1.97e-4,
            g=9.81,
            name="prototype",
        )
        base.update(changes)
        return cls(**base)

    @classmethod
    def paper(cls, **changes) -> "CMDParams":
        """Table I under the interpretation that reproduces eq (78) (see module docstring)."""
        base = dict(
            m_p=2.64,
            m_w=0.145,
            h=0.072,
            I_p=(0.0271, 0.0534, 0.0315),
            I_wx=5.12e-5,
            I_wyz=1.1e-4,
            r_w=0.030,
            r_r=0.0055,
            l=(-0.105, -0.063, 0.063, 0.105),
            alpha=(math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4),
            k_vw=2.3e-5,
            k_vr=1.01e-4,
            k_rw=1.97e-4,
            g=9.81,
            name="paper",
        )
        base.update(changes)
        return cls(**base)

    @classmethod
    def preset(cls, name: str, **changes) -> "CMDParams":
        """A preset by name (``"paper"`` or ``"prototype"``)."""
        presets = {"paper": cls.paper, "prototype": cls.prototype}
        if name not in presets:
            raise ParameterError("preset", name, f"one of {sorted(presets)}")
        return presets[name](**changes)

    def replace(self, **changes) -> "CMDParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def frictionless(self) -> "CMDParams":
        return self.replace(k_vw=0.0, k_vr=0.0, k_rw=0.0)

    # ------------------------------------------------------------------ derived
    # cached arrays are returned read-only: a frozen parameter set cannot be corrupted in place
    @property
    def n_w(self) -> int:
        return len(self.l)

    @cached_property
    def alpha_arr(self) -> np.ndarray:
        return _readonly(np.asarray(self.alpha))

    @cached_property
    def l_arr(self) -> np.ndarray:
        return _readonly(np.asarray(self.l))

    @cached_property
    def kinematic_matrix(self) -> np.ndarray:
        """J (n_w x 3): wheel rates = J @ (v_x, v_y, phi_dot). Equals ``Lambda.T``."""
        a = np.asarray(self.alpha)
        lv = np.asarray(self.l)
        return _readonly(-np.stack([1.0 / np.tan(a), np.ones_like(a), lv], axis=1) / self.r_w)

    @cached_property
    def Lambda(self) -> np.ndarray:
        """The paper's Lambda (3 x n_w): ``u = Lambda @ tau``."""
        return _readonly(self.kinematic_matrix.T.copy())

    @cached_property
    def Lambda_pinv(self) -> np.ndarray:
        """Minimum-norm allocation ``tau = Lambda^+ u`` (n_w x 3)."""
        return _readonly(np.linalg.pinv(self.Lambda))

    @cached_property
    def B_hat(self) -> np.ndarray:
        """The paper's B_hat (4 x 3): generalised force of ``u`` on ``v``."""
        return _readonly(np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0, self.r_w, 0]]))

    @cached_property
    def B(self) -> np.ndarray:
        """Input matrix (4 x n_w) of eq (26), from the virtual power of the motor torques.

        The torque ``tau_i`` does work on the relative rate ``theta_i_dot - theta_p_dot``, so
        ``B = [J^T; -1^T]``. ``B == B_hat @ Lambda`` is tested, not assumed.
        """
        return _readonly(np.vstack([self.kinematic_matrix.T, -np.ones((1, self.n_w))]))

    @cached_property
    def lumped(self) -> tuple:
        """Constants of the generated model code (see ``cmd_env/model/_generated.py``)."""
        from cmd_env.model import _generated

        return _generated.lumped_constants(self)


class CMDParamsBatch:
    """One parameter set per state of a batch (domain randomisation), for the batched model.

    ``rhs``, ``rhs_u``, ``rk4_step``, ``rk4_step_u``, ``drift_and_input`` accept it in place of a
    :class:`CMDParams` when the state batch has shape ``(N, 4)`` with ``N = len(batch)``. All
    sets must have the same number of wheels.

    Attributes: ``params`` (tuple of CMDParams), ``lumped_array`` (N, n_k), ``lumped`` (tuple of
    (N,) arrays, one per constant: the numpy kernels broadcast it), ``Lambda`` (N, 3, n_w).
    """

    def __init__(self, params_list):
        params = tuple(params_list)
        if not params or not all(isinstance(p, CMDParams) for p in params):
            raise ParameterError("params_list", params_list, "a non-empty sequence of CMDParams")
        n_w = params[0].n_w
        if any(p.n_w != n_w for p in params):
            raise ParameterError("params_list", [p.n_w for p in params], "the same n_w for every set")
        self.params = params
        self.n_w = n_w
        self.lumped_array = _readonly(np.array([p.lumped for p in params], dtype=float))
        self.lumped = tuple(_readonly(np.ascontiguousarray(c)) for c in self.lumped_array.T)
        self.Lambda = _readonly(np.stack([p.Lambda for p in params]))

    def __len__(self) -> int:
        return len(self.params)

    def body_inputs(self, tau) -> np.ndarray:
        """``u_n = Lambda_n tau_n`` (N, 3) for torques ``tau`` of shape (N, n_w)."""
        from cmd_env.errors import StateShapeError

        tau = np.asarray(tau, dtype=float)
        if tau.shape != (len(self), self.n_w):
            raise StateShapeError(
                f"a CMDParamsBatch of {len(self)} sets needs tau of shape ({len(self)}, {self.n_w}); "
                f"got {tau.shape}"
            )
        return np.einsum("nij,nj->ni", self.Lambda, tau)
