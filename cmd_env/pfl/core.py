"""Partial feedback linearisation of the CMD (paper section IV, eqs 51-77), batched.

Everything here is built on the model's input-affine form ``v_dot = f(p, v) + G(p) u``
(:func:`cmd_env.model.drift_and_input`, the generated kernels of ``cmd_env.model``); no
equation of motion is retyped. With ``x = [p, v]`` (8 states, the paper's ``x_1..x_8``):

* ``P(x)`` (eq 51): rows ``(v_x, phi_dot, theta_p_dot)`` of ``G`` -- the paper's
  ``g_5, g_7, g_8`` rows;
* ``g~_6 = G[v_y] P^-1`` (eq 53): how the v_y acceleration responds to ``w``;
* the feedback (eq 54 with ``v = P u``): ``u = P^-1 (w - f[v_x, phi_dot, theta_p_dot])`` gives
  ``v_x_dot = w_1``, ``phi_ddot = w_2``, ``theta_p_ddot = w_3`` exactly;
* ``f_vy(x, w)`` (eq 77): the v_y acceleration under that feedback,
  ``f_6 - g~_6 . f[0, 2, 3] + g~_6 . w``;
* the state transform ``T`` (eq 61) ``z_6 = v_y - g~_61 v_x - g~_62 phi_dot - g~_63 theta_p_dot``
  and its inverse (``g~_6`` depends on ``theta_p = x_4 = z_4`` only, because ``M`` does and
  ``B_hat`` is constant, so ``T^-1`` is explicit);
* the chain ``w -> u -> tau``: ``tau = Lambda^+ u`` or the torque-limited QP of eq (29).

``P`` is singular where ``cos(theta_p) + i = 0`` (``i`` the eq-78 coefficient): for the paper
preset at ``theta_p ~ +-2.146 rad`` (:func:`singular_pitch`; the paper's "~2.4 rad" is not
consistent with its own ``i = 0.54``). Near it a :class:`SingularityError` is raised instead of
returning inf/NaN.

Complex inputs are supported (complex-step differentiation): :func:`cmd_env.model.drift_and_input`
keeps complex dtypes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_env.errors import InfeasibleError, StateShapeError
from cmd_env.model.dynamics import drift_and_input, kinematics_rhs
from cmd_env.model.params import CMDParams
from cmd_env.model.validation import check_last_dim

#: default relative determinant threshold: ``|det P| <= RCOND * prod(row norms of P)`` is
#: treated as singular.
RCOND = 1e-9

_ROWS = (0, 2, 3)  # v_x, phi_dot, theta_p_dot rows of v (the paper's x_5, x_7, x_8)


class SingularityError(InfeasibleError):
    """The input transform ``P(x)`` of eq (51) is (numerically) singular at this state.

    Subclasses :class:`cmd_env.errors.InfeasibleError` (hence ``ValueError``). Attributes:
    ``theta_p`` (the offending pitch angles), ``singular_pitch`` (where P is singular).
    """

    def __init__(self, msg: str, theta_p=None, singular_pitch_value=None):
        self.theta_p = theta_p
        self.singular_pitch = singular_pitch_value
        super().__init__(msg)


@dataclass(frozen=True)
class PFLTerms:
    """The pieces of the PFL at a (batch of) state(s).

    Attributes: ``f`` (..., 4) drift; ``G`` (..., 4, 3) input matrix; ``P`` (..., 3, 3);
    ``P_inv`` (..., 3, 3); ``g6`` (..., 3) the row ``g~_6`` of eq (53); ``det`` (...,) det P.
    """

    f: np.ndarray
    G: np.ndarray
    P: np.ndarray
    P_inv: np.ndarray
    g6: np.ndarray
    det: np.ndarray


def _pv(p, v):
    return check_last_dim(p, 4, "p"), check_last_dim(v, 4, "v")


def pfl_terms(p, v, params: CMDParams, rcond: float = RCOND) -> PFLTerms:
    """All PFL quantities at states ``(p, v)`` (..., 4); raises :class:`SingularityError`."""
    p, v = _pv(p, v)
    f, G = drift_and_input(p, v, params)
    P = G[..., _ROWS, :]
    det = np.linalg.det(P)
    scale = np.prod(np.linalg.norm(P.real, axis=-1), axis=-1)
    bad = ~(np.abs(det.real) > rcond * scale)
    if np.any(bad):
        th = np.broadcast_to(p[..., 3].real, det.shape)[bad]
        raise SingularityError(
            f"input transform P(x) of eq (51) is singular (|det P| <= {rcond:g} * scale) at "
            f"theta_p = {np.array2string(np.asarray(th)[:5], precision=6)} rad: P is singular "
            f"where cos(theta_p) + i = 0, i.e. |theta_p| = {singular_pitch(params):.6f} rad for "
            "these parameters; keep |theta_p| away from it",
            theta_p=th,
            singular_pitch_value=singular_pitch(params),
        )
    P_inv = np.linalg.inv(P)
    g6 = np.einsum("...j,...jk->...k", G[..., 1, :], P_inv)
    return PFLTerms(f=f, G=G, P=P, P_inv=P_inv, g6=g6, det=det)


def input_transform(p, v, params: CMDParams) -> np.ndarray:
    """``P(x)`` (..., 3, 3) of eq (51) (rows v_x, phi_dot, theta_p_dot of G)."""
    p, v = _pv(p, v)
    return drift_and_input(p, v, params)[1][..., _ROWS, :]


def g_tilde6(p, v, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """``[g~_61, g~_62, g~_63]`` (..., 3) of eq (53)."""
    return pfl_terms(p, v, params, rcond).g6


def pfl_u(p, v, w, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """Linearising feedback ``u = P^-1 (w - f[v_x, phi_dot, theta_p_dot])`` (..., 3).

    Under it ``(v_x_dot, phi_ddot, theta_p_ddot) = w`` exactly (eqs 54, 69, 71, 72).
    """
    w = check_last_dim(w, 3, "w")
    t = pfl_terms(p, v, params, rcond)
    rhs = w - t.f[..., _ROWS]
    return np.einsum("...ij,...j->...i", t.P_inv, rhs)


def f_vy(p, v, w, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """v_y acceleration (...,) under the PFL for PFL input ``w`` (eq 77)."""
    w = check_last_dim(w, 3, "w")
    t = pfl_terms(p, v, params, rcond)
    return t.f[..., 1] + np.einsum("...k,...k->...", t.g6, w - t.f[..., _ROWS])


def u_to_tau(u, params: CMDParams, tau_bar: float | None = None) -> np.ndarray:
    """Wheel torques for body inputs ``u``: ``Lambda^+ u``, or the QP of eq (29) if ``tau_bar``."""
    from cmd_env.allocation import allocate

    return allocate(u, params, tau_bar=tau_bar)


def w_to_tau(p, v, w, params: CMDParams, tau_bar: float | None = None, rcond: float = RCOND):
    """The chain ``w -> u -> tau`` (eq 54, then ``tau = Lambda^+ u`` or eq 29)."""
    return u_to_tau(pfl_u(p, v, w, params, rcond), params, tau_bar)


def _split_x(x):
    x = check_last_dim(x, 8, "x")
    return x, x[..., :4], x[..., 4:]


def state_transform(x, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """``z = T(x)`` of eq (61) for ``x = [p, v]`` (..., 8)."""
    x, p, v = _split_x(x)
    g6 = g_tilde6(p, v, params, rcond)
    z = x.copy()
    z[..., 5] = v[..., 1] - np.einsum("...k,...k->...", g6, v[..., _ROWS])
    return z


def inverse_state_transform(z, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """``x = T^-1(z)``: ``g~_6`` depends on ``z_4 = theta_p`` only, so the inverse is explicit."""
    z, p, v = _split_x(z)
    g6 = g_tilde6(p, v, params, rcond)  # velocities do not enter g~_6 (tested)
    x = z.copy()
    x[..., 5] = z[..., 5] + np.einsum("...k,...k->...", g6, v[..., _ROWS])
    return x


def closed_loop_rhs(x, w, params: CMDParams, rcond: float = RCOND) -> np.ndarray:
    """``x_dot = [Psi(p) v, f + G u(x, w)]`` with ``u`` the PFL feedback evaluated at ``x``."""
    x, p, v = _split_x(x)
    w = check_last_dim(w, 3, "w")
    t = pfl_terms(p, v, params, rcond)
    u = np.einsum("...ij,...j->...i", t.P_inv, w - t.f[..., _ROWS])
    vdot = t.f + np.einsum("...ij,...j->...i", t.G, u)
    return np.concatenate([kinematics_rhs(p, v), vdot], axis=-1)


_SINGULAR_CACHE: dict = {}


def singular_pitch(params: CMDParams) -> float:
    """Smallest ``theta_p`` in (0, pi) with ``det P = 0`` (found numerically; Brent's method).

    ``det P`` depends on ``theta_p`` only. Returns ``math.inf`` when ``P`` is nonsingular on
    the whole of (0, pi) (e.g. heavy wheels, ``i > 1``). By symmetry ``-theta`` is also
    singular for symmetric parameters.
    """
    key = params
    if key in _SINGULAR_CACHE:
        return _SINGULAR_CACHE[key]
    from scipy.optimize import brentq

    def det(th):
        p = np.zeros(np.shape(th) + (4,))
        p[..., 3] = th
        G = drift_and_input(p, np.zeros(4), params)[1]
        return np.linalg.det(G[..., _ROWS, :])

    grid = np.linspace(0.0, math.pi, 2001)
    d = det(grid)
    idx = np.nonzero(np.sign(d[1:]) != np.sign(d[:-1]))[0]
    if idx.size == 0:
        out = math.inf
    else:
        j = int(idx[0])
        out = float(brentq(lambda t: float(det(np.array(t))), grid[j], grid[j + 1], xtol=1e-15, rtol=1e-15))
    _SINGULAR_CACHE[key] = out
    return out


def check_w(w) -> np.ndarray:
    """``w`` as an array (..., 3) of finite values (raises StateShapeError otherwise)."""
    w = check_last_dim(w, 3, "w")
    if not np.all(np.isfinite(w)):
        raise StateShapeError("w contains NaN or inf")
    return w
