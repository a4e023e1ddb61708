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
"""

from __future__ import annotations

import cmath

import numpy as np

from cmd_env.model import _generated as gen
from cmd_env.model.params import CMDParams

_REAL = gen.SCALAR
_CPLX = gen.instantiate(cmath.sin, cmath.cos)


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
        self._nz = tuple(i for i in range(4) if self.n[i] != 0.0)  # rows that f_vy needs
        self.Bp = tuple(tuple(float(x) for x in row) for row in np.linalg.pinv(Bh))
        self.rcond = rcond
        # scale of the denominator n.M e_1 at the upright pose, for the singularity test
        M0 = _REAL["mass_matrix"](0.0, self.k)
        self.den_scale = abs(sum(self.n[i] * M0[4 * i + 1] for i in range(4)))

    # ---------------------------------------------------------------- building blocks
    def _Mb(self, theta, vx, vy, dphi, dth):
        """``M`` (16 entries) and ``b = C v + G - F v`` (4) from the generated kernels; the
        complex instantiation when any argument is complex (complex-step derivatives)."""
        C_ = complex
        kern = _CPLX if (type(theta) is C_ or type(vx) is C_ or type(vy) is C_
                         or type(dphi) is C_ or type(dth) is C_) else _REAL
        return kern["mass_matrix"](theta, self.k), kern["bias"](theta, vx, vy, dphi, dth, self.k)

    def _Mr(self, theta, vx, vy, dphi, dth):
        M, b = self._Mb(theta, vx, vy, dphi, dth)
        return M, [-b[0], -b[1], -b[2], -b[3]]

    def _den(self, M):
        n = self.n
        return n[0] * M[1] + n[1] * M[5] + n[2] * M[9] + n[3] * M[13]

    def f_vy(self, theta, vx, vy, dphi, dth, w1=0.0, w2=0.0, w3=0.0):
        """v_y acceleration under the PFL (eq 77): ``n.(r - M e_w) / n.M e_1``, inlined."""
        C_ = complex
        M, b = self._Mb(theta, vx, vy, dphi, dth)
        num = 0.0
        den = 0.0
        n = self.n
        for i in self._nz:
            ni = n[i]
            c = 4 * i
            num -= ni * (b[i] + M[c] * w1 + M[c + 2] * w2 + M[c + 3] * w3)
            den += ni * M[c + 1]
        if not abs(den.real if type(den) is C_ else den) > self.rcond * self.den_scale:
            self._singular()
        return num / den

    def _singular(self):
        from cmd_env.pfl.core import SingularityError, singular_pitch

        raise SingularityError(
            "input transform P(x) of eq (51) is singular: |theta_p| is at "
            f"{singular_pitch(self.params):.6f} rad for these parameters",
            singular_pitch_value=singular_pitch(self.params),
        )

    def _a(self, M, r, w1, w2, w3):
        n = self.n
        den = self._den(M)
        if not abs(den.real if isinstance(den, complex) else den) > self.rcond * self.den_scale:
            self._singular()
        num = n[0] * r[0] + n[1] * r[1] + n[2] * r[2] + n[3] * r[3]
        # n . M (w1 e0 + w2 e2 + w3 e3)
        for j, wj in ((0, w1), (2, w2), (3, w3)):
            if wj:
                num -= wj * (n[0] * M[j] + n[1] * M[4 + j] + n[2] * M[8 + j] + n[3] * M[12 + j])
        return num / den

    def u(self, theta, vx, vy, dphi, dth, w1, w2, w3):
        """PFL feedback ``u`` (3-tuple) and the resulting v_y acceleration: ``(u, a)``.

        ``u = B_hat^+ (M v_dot - r)`` with ``v_dot = (w1, a, w2, w3)``, ``a`` from eq (77).
        """
        M, r = self._Mr(theta, vx, vy, dphi, dth)
        a = self._a(M, r, w1, w2, w3)
        res = [M[c] * w1 + M[c + 1] * a + M[c + 2] * w2 + M[c + 3] * w3 - r[i]
               for i, c in ((0, 0), (1, 4), (2, 8), (3, 12))]
        B0, B1, B2 = self.Bp
        u = (B0[0] * res[0] + B0[1] * res[1] + B0[2] * res[2] + B0[3] * res[3],
             B1[0] * res[0] + B1[1] * res[1] + B1[2] * res[2] + B1[3] * res[3],
             B2[0] * res[0] + B2[1] * res[1] + B2[2] * res[2] + B2[3] * res[3])
        return u, a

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
