"""Scalar (pure Python float / complex) fast path of the PFL, for controllers.

Same mathematics as :mod:`cmd_env.pfl.core`, organised for one state at a time without numpy
overhead. It uses the model's generated kernels ``mass_matrix`` and ``bias``
(``C v + G - F v``; ``cmd_env.model._generated``; nothing is retyped) and the identity

    M(p) v_dot = r(p, v) + B_hat u,        r = F v - C(p, v) v - G(p)     (eq 28)

Under the PFL, ``v_dot = (w_1, a, w_2, w_3)`` with ``a`` the v_y acceleration. Multiplying by
the left null vector ``n`` of ``B_hat`` (``n^T B_hat = 0``) removes ``u``:

    a = [n.r - n.M (w_1 e_0 + w_2 e_2 + w_3 e_3)] / (n.M e_1)                     (= eq 77)

and the torque follows from ``u = B_hat^+ (M v_dot - r)`` (exact: ``M v_dot - r`` lies in the
range of ``B_hat``). ``n.M e_1 = 0`` exactly where ``P`` of eq (51) is singular. Tests check
this path against the ``P^-1`` route of :mod:`cmd_env.pfl.core` to ~1e-12.

Complex arguments are accepted (the kernels are instantiated with ``cmath``), so
``imag(f(x + i h)) / h`` is an exact derivative (complex step).

Compiled: the arithmetic of :meth:`ScalarPFL.f_vy` and :meth:`ScalarPFL.u` is the module-level
functions :func:`f_vy_real`, :func:`f_vy_complex`, :func:`u_real` over the generated kernels
(numba-compiled with :func:`cmd_env.model._fast.jit`, plain Python without numba); the methods
call them (one implementation; the controllers and :func:`cmd_env.analysis.steady_state.
newton_theta_ss` call them from compiled code too). A complex evaluation promotes every argument
to complex, which leaves the real parts bit-identical to mixed float/complex arithmetic (a zero
imaginary part adds exact zeros) and the complex-step derivatives equal.
"""

from __future__ import annotations

import cmath
import types

import numpy as np

from cmd_env.model import _fast
from cmd_env.model import _generated as gen
from cmd_env.model.params import CMDParams

_REAL = gen.SCALAR
_CPLX = gen.instantiate(cmath.sin, cmath.cos)


def _renamed(f, name):
    """``f`` under another name (numba's cache is keyed by the qualified name and line: the
    cmath instantiation of a kernel must not share the real one's cache entries)."""
    g = types.FunctionType(f.__code__.replace(co_name=name), f.__globals__, name)
    g.__qualname__ = name
    return g


_mass_r = _fast.jit(_REAL["mass_matrix"])
_bias_r = _fast.jit(_REAL["bias"])
_mass_c = _fast.jit(_renamed(_CPLX["mass_matrix"], "mass_matrix_cmath"))
_bias_c = _fast.jit(_renamed(_CPLX["bias"], "bias_cmath"))


@_fast.jit(inline=True)
def _f_vy_sum(M, b, n, w1, w2, w3, thr):
    """``(n.(r - M e_w) / n.M e_1, ok)`` over the rows with ``n_i != 0`` (in order); ``ok`` is
    False where the PFL is singular (``|n.M e_1| <= thr``)."""
    num = 0.0 * b[0]
    den = 0.0 * M[1]
    if n[0] != 0.0:
        num -= n[0] * (b[0] + M[0] * w1 + M[2] * w2 + M[3] * w3)
        den += n[0] * M[1]
    if n[1] != 0.0:
        num -= n[1] * (b[1] + M[4] * w1 + M[6] * w2 + M[7] * w3)
        den += n[1] * M[5]
    if n[2] != 0.0:
        num -= n[2] * (b[2] + M[8] * w1 + M[10] * w2 + M[11] * w3)
        den += n[2] * M[9]
    if n[3] != 0.0:
        num -= n[3] * (b[3] + M[12] * w1 + M[14] * w2 + M[15] * w3)
        den += n[3] * M[13]
    if not abs(den.real) > thr:
        return num, False
    return num / den, True


@_fast.jit
def f_vy_real(theta, vx, vy, dphi, dth, w1, w2, w3, k, n, thr):
    """v_y acceleration under the PFL (eq 77) at real arguments: ``(value, ok)``."""
    return _f_vy_sum(_mass_r(theta, k), _bias_r(theta, vx, vy, dphi, dth, k), n, w1, w2, w3, thr)


@_fast.jit
def f_vy_complex(theta, vx, vy, dphi, dth, w1, w2, w3, k, n, thr):
    """:func:`f_vy_real` at complex arguments (all complex128; complex-step derivatives)."""
    return _f_vy_sum(_mass_c(theta, k), _bias_c(theta, vx, vy, dphi, dth, k), n, w1, w2, w3, thr)


@_fast.jit
def u_real(theta, vx, vy, dphi, dth, w1, w2, w3, k, n, Bp, thr):
    """PFL feedback ``u = B_hat^+ (M v_dot - r)`` and the v_y acceleration ``a`` (eq 77) at
    real arguments: ``(u0, u1, u2, a, ok)``; ``ok`` False where the PFL is singular."""
    M = _mass_r(theta, k)
    b = _bias_r(theta, vx, vy, dphi, dth, k)
    r0, r1, r2, r3 = -b[0], -b[1], -b[2], -b[3]
    den = n[0] * M[1] + n[1] * M[5] + n[2] * M[9] + n[3] * M[13]
    if not abs(den) > thr:
        return 0.0, 0.0, 0.0, 0.0, False
    num = n[0] * r0 + n[1] * r1 + n[2] * r2 + n[3] * r3
    # n . M (w1 e0 + w2 e2 + w3 e3)
    if w1:
        num -= w1 * (n[0] * M[0] + n[1] * M[4] + n[2] * M[8] + n[3] * M[12])
    if w2:
        num -= w2 * (n[0] * M[2] + n[1] * M[6] + n[2] * M[10] + n[3] * M[14])
    if w3:
        num -= w3 * (n[0] * M[3] + n[1] * M[7] + n[2] * M[11] + n[3] * M[15])
    a = num / den
    e0 = M[0] * w1 + M[1] * a + M[2] * w2 + M[3] * w3 - r0
    e1 = M[4] * w1 + M[5] * a + M[6] * w2 + M[7] * w3 - r1
    e2 = M[8] * w1 + M[9] * a + M[10] * w2 + M[11] * w3 - r2
    e3 = M[12] * w1 + M[13] * a + M[14] * w2 + M[15] * w3 - r3
    B0, B1, B2 = Bp
    return (B0[0] * e0 + B0[1] * e1 + B0[2] * e2 + B0[3] * e3,
            B1[0] * e0 + B1[1] * e1 + B1[2] * e2 + B1[3] * e3,
            B2[0] * e0 + B2[1] * e1 + B2[2] * e2 + B2[3] * e3, a, True)


class ScalarPFL:
    """Per-parameter-set precomputation plus scalar PFL evaluations.

    Methods take ``theta, v_x, v_y, dphi, dth`` (pitch, body velocities, yaw rate, pitch rate)
    and ``w = (w1, w2, w3)``; they accept floats or complex numbers.
    """

    def __init__(self, params: CMDParams, rcond: float = 1e-12):
        self.params = params
        self.k = params.lumped
        Bh = params.B_hat
        # left null vector of B_hat (4 x 3, rank 3)
        U, s, Vt = np.linalg.svd(Bh)
        n = U[:, -1]
        n = n / n[np.argmax(np.abs(n))]
        n[np.abs(n) < 1e-15] = 0.0
        self.n = tuple(float(x) for x in n)
        self.Bp = tuple(tuple(float(x) for x in row) for row in np.linalg.pinv(Bh))
        self.rcond = rcond
        # scale of the denominator n.M e_1 at the upright pose, for the singularity test
        M0 = _REAL["mass_matrix"](0.0, self.k)
        self.den_scale = abs(sum(self.n[i] * M0[4 * i + 1] for i in range(4)))
        self.thr = self.rcond * self.den_scale  # |n.M e_1| <= thr: singular

    # ---------------------------------------------------------------- evaluations
    def f_vy(self, theta, vx, vy, dphi, dth, w1=0.0, w2=0.0, w3=0.0):
        """v_y acceleration under the PFL (eq 77): ``n.(r - M e_w) / n.M e_1`` -- compiled
        (:func:`f_vy_real`, or :func:`f_vy_complex` when any argument is complex)."""
        C_ = complex
        if (type(theta) is C_ or type(vx) is C_ or type(vy) is C_ or type(dphi) is C_ or type(dth) is C_
                or type(w1) is C_ or type(w2) is C_ or type(w3) is C_):
            z, ok = f_vy_complex(C_(theta), C_(vx), C_(vy), C_(dphi), C_(dth), C_(w1), C_(w2), C_(w3), self.k,
                                 self.n, self.thr)
        else:
            z, ok = f_vy_real(float(theta), float(vx), float(vy), float(dphi), float(dth), float(w1), float(w2),
                              float(w3), self.k, self.n, self.thr)
        if not ok:
            self._singular()
        return z

    def _singular(self):
        from cmd_env.pfl.core import SingularityError, singular_pitch

        raise SingularityError(
            "input transform P(x) of eq (51) is singular: |theta_p| is at "
            f"{singular_pitch(self.params):.6f} rad for these parameters",
            singular_pitch_value=singular_pitch(self.params),
        )

    def u(self, theta, vx, vy, dphi, dth, w1, w2, w3):
        """PFL feedback ``u`` (3-tuple) and the resulting v_y acceleration: ``(u, a)``.

        ``u = B_hat^+ (M v_dot - r)`` with ``v_dot = (w1, a, w2, w3)``, ``a`` from eq (77);
        real arguments (compiled: :func:`u_real`)."""
        u0, u1, u2, a, ok = u_real(float(theta), float(vx), float(vy), float(dphi), float(dth), float(w1), float(w2),
                                   float(w3), self.k, self.n, self.Bp, self.thr)
        if not ok:
            self._singular()
        return (u0, u1, u2), a

    def tau(self, u):
        """Minimum-norm torques ``Lambda^+ u`` as a list of floats."""
        Lp = self._Lp
        return [Lp[i][0] * u[0] + Lp[i][1] * u[1] + Lp[i][2] * u[2] for i in range(len(Lp))]

    @property
    def _Lp(self):
        try:
            return self.__Lp
        except AttributeError:
            self.__Lp = tuple(tuple(float(x) for x in row) for row in self.params.Lambda_pinv)
            return self.__Lp

    # ---------------------------------------------------------------- steady state
    def f_ss(self, theta, vx, vy, dphi):
        """``f_vy,ss``: v_y acceleration with ``w = 0``, ``theta_p_dot = 0``."""
        return self.f_vy(theta, vx, vy, dphi, 0.0)

    def f_ss_and_dtheta(self, theta, vx, vy, dphi, h=1e-30):
        """``(f_ss, d f_ss / d theta)`` in one complex-step evaluation (exact to rounding)."""
        z = self.f_vy(complex(theta, h), vx, vy, dphi, 0.0)
        return z.real, z.imag / h


_CACHE: dict = {}


def scalar_pfl(params: CMDParams) -> ScalarPFL:
    """A cached :class:`ScalarPFL` for ``params`` (parameters are frozen and hashable)."""
    obj = _CACHE.get(params)
    if obj is None:
        obj = _CACHE[params] = ScalarPFL(params)
    return obj


__all__ = ["ScalarPFL", "scalar_pfl"]
