"""Roller geometry of the MuJoCo Mecanum wheel (pure numpy; no MuJoCo import).

A wheel carries ``N`` rollers evenly spaced about its spin axis ``b_x``. Roller ``k`` sits at
wheel angle ``psi_k = 2 pi k / N``; when it is at the bottom (``beta = theta_i + psi_k = 0``)
its centre is ``R_c`` below the axle and its axis is the paper's ``r_i = Rz(alpha_i) b_x``.

Two roller shapes are offered (``RollerGeometry.shape``):

* ``"ellipsoid"`` (default): a barrel approximated by an ellipsoid with semi-axes
  ``(A, b, b)``, ``A`` along the roller axis. ``b = r_r`` (the paper's roller radius, so the
  roller spin rate of eq (7) is reproduced at the roller centre) and ``A``, ``R_c`` are chosen
  so that the envelope of the N barrels is as round as possible (minimum peak-to-peak axle
  height) with mean axle height ``r_w``.
* ``"sphere"``: N tangent spheres of radius ``rho = R_c sin(pi/N)``, ``R_c + rho`` chosen
  so that the mean axle height is ``r_w``. Polygonal for small N (ripple ~ ``R_c (1-cos(pi/N))``).

For a roller whose axis makes angle ``beta`` with the bottom position, the lowest point of the
shape is ``H(beta)`` below the axle (the *axle height* when that roller carries the wheel):

    ellipsoid:  H = R_c cos(beta) + sqrt(b^2 + (A^2 - b^2) sin^2(alpha) sin^2(beta))
    sphere:     H = R_c cos(beta) + rho

(support function of the ellipsoid along -z). The wheel's rolling radius equals the axle height:
the contact point moves along ``b_y`` at ``theta_dot * H`` relative to the axle. The lowest point
also moves along the axle by

    dx = -(A^2 - b^2) cos(alpha) sin(alpha) sin(beta) / sqrt(Q_zz)

which jumps sign at every roller transition: this is the moving ``l_i`` that the paper predicts
as a cyclic disturbance torque about ``b_z``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from cmd_env.errors import ParameterError

SHAPES = ("ellipsoid", "sphere")


@dataclass(frozen=True)
class RollerGeometry:
    """Shape of the rollers of one wheel (all wheels of a CMD share ``r_w``, ``r_r``, ``N``).

    Attributes:
        shape: ``"ellipsoid"`` or ``"sphere"``.
        n_rollers: rollers per wheel.
        R_c: distance of a roller centre from the wheel axis [m].
        A: semi-axis along the roller axis [m] (``= b`` for spheres).
        b: cross-section radius of the roller at its centre [m] (roller spin radius).
        alpha: |roller angle| used for the design [rad] (the envelope depends on sin^2 alpha).
    """

    shape: str
    n_rollers: int
    R_c: float
    A: float
    b: float
    alpha: float

    # -------------------------------------------------------------- envelope
    def height(self, beta) -> np.ndarray:
        """Lowest point of one roller below the axle at angle ``beta`` from the bottom [m]."""
        beta = np.asarray(beta, dtype=float)
        if self.shape == "sphere":
            return self.R_c * np.cos(beta) + self.b
        s2 = math.sin(self.alpha) ** 2
        return self.R_c * np.cos(beta) + np.sqrt(
            self.b**2 + (self.A**2 - self.b**2) * s2 * np.sin(beta) ** 2
        )

    def contact_dx(self, beta, alpha=None) -> np.ndarray:
        """Offset along the axle of the lowest point of the roller at ``beta`` [m].

        ``alpha`` (signed) defaults to the design angle; the sign of the offset follows it.
        """
        a = self.alpha if alpha is None else alpha
        beta = np.asarray(beta, dtype=float)
        if self.shape == "sphere":
            return np.zeros_like(beta)
        qzz = self.b**2 + (self.A**2 - self.b**2) * math.sin(a) ** 2 * np.sin(beta) ** 2
        return -(self.A**2 - self.b**2) * math.cos(a) * math.sin(a) * np.sin(beta) / np.sqrt(qzz)

    def contact_axial(self, beta, alpha=None) -> np.ndarray:
        """Position of the lowest point of the roller at ``beta`` along the roller's own axis,
        from the roller centre [m] (the axial coordinate of the support point along -z):

            s = -A^2 sin(alpha) sin(beta) / sqrt(Q_zz)

        ``alpha`` (signed) defaults to the design angle. ``0`` for spheres (no axis)."""
        a = self.alpha if alpha is None else alpha
        beta = np.asarray(beta, dtype=float)
        if self.shape == "sphere":
            return np.zeros_like(beta)
        qzz = self.b**2 + (self.A**2 - self.b**2) * math.sin(a) ** 2 * np.sin(beta) ** 2
        return -self.A**2 * math.sin(a) * np.sin(beta) / np.sqrt(qzz)

    def handover_axial(self) -> float:
        """``|s|`` of the lowest point at the roller hand-over ``beta = pi / N`` [m]: where along
        its axis a roller stops carrying the wheel on a level floor -- the end of a real,
        truncated roller (``MujocoOptions.roller_truncation``)."""
        return float(abs(self.contact_axial(math.pi / self.n_rollers)))

    def wheel_height(self, theta) -> np.ndarray:
        """Axle height of a wheel at absolute wheel angle ``theta`` (envelope of all rollers)."""
        beta = self.active_beta(theta)
        ks = 2.0 * math.pi / self.n_rollers * np.arange(-2, 3)
        return np.max(self.height(beta[..., None] + ks), axis=-1)

    def active_beta(self, theta) -> np.ndarray:
        """Angle from the bottom of the roller that carries the wheel at wheel angle ``theta``.

        Roller ``k`` is at ``beta = theta + 2 pi k / N``; the carrying one is the one nearest the
        bottom (for these convex, evenly spaced shapes the envelope is attained there).
        """
        step = 2.0 * math.pi / self.n_rollers
        theta = np.asarray(theta, dtype=float)
        return theta - step * np.round(theta / step)

    def ripple(self, n: int = 2001) -> tuple[float, float]:
        """(mean, peak-to-peak) axle height over one roller period [m]."""
        beta = np.linspace(-math.pi / self.n_rollers, math.pi / self.n_rollers, n)
        h = self.wheel_height(beta)
        return float(np.mean(h)), float(np.max(h) - np.min(h))

    def roller_mass_inertia(self, mass: float) -> tuple[float, float]:
        """(I_axis, I_perp) of a solid roller of this shape and ``mass`` about its centre."""
        if self.shape == "sphere":
            i = 0.4 * mass * self.b**2
            return i, i
        return 0.4 * mass * self.b**2, 0.2 * mass * (self.A**2 + self.b**2)


def design_rollers(
    r_w: float, r_r: float, n_rollers: int, alpha: float, shape: str = "ellipsoid",
    semi_axis: float | None = None,
) -> RollerGeometry:
    """Choose ``(R_c, A)`` (cached: the design is a pure function of its arguments)."""
    try:
        hash((r_w, r_r, n_rollers, alpha, shape, semi_axis))
    except TypeError:
        return _design_rollers(r_w, r_r, n_rollers, alpha, shape, semi_axis)
    return _design_cached(r_w, r_r, n_rollers, alpha, shape, semi_axis)


@functools.lru_cache(maxsize=256)
def _design_cached(r_w, r_r, n_rollers, alpha, shape, semi_axis):
    return _design_rollers(r_w, r_r, n_rollers, alpha, shape, semi_axis)


def _design_rollers(
    r_w: float, r_r: float, n_rollers: int, alpha: float, shape: str = "ellipsoid",
    semi_axis: float | None = None,
) -> RollerGeometry:
    """Choose ``(R_c, A)`` for ``n_rollers`` rollers so that the wheel is as round as possible.

    Ellipsoid: ``b = r_r``; for each trial ``A`` the centre radius ``R_c`` is solved so that the
    mean axle height over a roller period is ``r_w``; ``A`` minimises the peak-to-peak ripple
    (the ripple is that of the true envelope, the highest of the carrying roller and its
    neighbours, so a bulging barrel cannot hide a dip; ``b <= A <= 1.5 A_curv`` with
    ``A_curv = sqrt(b^2 + R_c b / sin^2 alpha)`` the curvature-matched value). Neighbouring
    barrels may overlap in space; rollers never collide with each other in the model.
    Sphere: tangent spheres, ``rho = R_c sin(pi/N)``, mean axle height ``r_w``.
    """
    if shape not in SHAPES:
        raise ParameterError("roller_shape", shape, f"one of {SHAPES}")
    if not isinstance(n_rollers, (int, np.integer)) or n_rollers < 3:
        raise ParameterError("n_rollers", n_rollers, "an integer >= 3 rollers per wheel")
    n = int(n_rollers)
    half = math.pi / n
    beta = np.linspace(-half, half, 1001)
    sa = abs(math.sin(alpha))

    if shape == "sphere":
        # mean of R_c cos(beta) over the period = R_c sin(half)/half
        mean_cos = math.sin(half) / half
        R_c = r_w / (mean_cos + math.sin(half))
        rho = R_c * math.sin(half)
        return RollerGeometry("sphere", n, R_c, rho, rho, abs(alpha))

    b = r_r
    ks = 2.0 * half * np.arange(-2, 3)[:, None]  # the carrying roller and two on each side

    def env(R_c, A):
        bb = beta[None, :] + ks
        h = R_c * np.cos(bb) + np.sqrt(b**2 + (A**2 - b**2) * sa**2 * np.sin(bb) ** 2)
        return h.max(axis=0)

    def rc_for(A):
        return brentq(lambda R: float(np.mean(env(R, A))) - r_w, 0.2 * r_w, r_w)

    def ptp(A):
        h = env(rc_for(A), A)
        return float(h.max() - h.min())

    a_curv = math.sqrt(b**2 + (r_w - r_r) * b / sa**2)
    if semi_axis is not None:
        try:
            A = float(semi_axis)
        except (TypeError, ValueError):
            A = float("nan")
        if isinstance(semi_axis, (bool, np.bool_, str)) or not (b <= A <= 3 * a_curv):
            raise ParameterError("roller_semi_axis", semi_axis, f"a length {b:g} <= A <= {3 * a_curv:g} m")
        return RollerGeometry("ellipsoid", n, rc_for(A), A, b, abs(alpha))
    res = minimize_scalar(ptp, bounds=(b, 1.5 * a_curv), method="bounded", options={"xatol": 1e-8})
    A = float(res.x)
    return RollerGeometry("ellipsoid", n, rc_for(A), A, b, abs(alpha))
