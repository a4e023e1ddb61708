"""The reduced dynamics ``M(p) v_dot + C(p, v) v + G(p) = F v + B tau`` (eq 26), batched.

Thin wrappers over the generated kernels (``_generated.py``, produced from
``derivation.py``). Arrays carry a leading batch shape ``(...)``; single states of shape
``(4,)`` take a pure-Python fast path (same generated source, ``math`` instead of numpy).
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.model import _fast
from cmd_env.model import _generated as gen
from cmd_env.errors import StateShapeError
from cmd_env.model.params import CMDParams, CMDParamsBatch
from cmd_env.model.validation import check_last_dim

_NP = gen.NUMPY
_SC = gen.SCALAR


def _assemble(entries, shape, n=4) -> np.ndarray:
    out = np.empty(tuple(shape) + (n, n))
    for idx, e in enumerate(entries):
        out[..., idx // n, idx % n] = e
    return out


def _pv(p, v):
    p = check_last_dim(p, 4, "p")
    v = check_last_dim(v, 4, "v")
    return p, v


def kinematics_rhs(p, v):
    """p_dot = Psi(p) v: (x_dot, y_dot, phi_dot, theta_p_dot)."""
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    vx, vy = v[..., 0], v[..., 1]
    return np.stack(np.broadcast_arrays(c * vx - s * vy, s * vx + c * vy, v[..., 2], v[..., 3]), -1)


def rhs_u(p, v, u, params: CMDParams):
    """(p_dot, v_dot) for body inputs ``u = Lambda tau`` of shape (..., 3) (eq 28)."""
    p, v = _pv(p, v)
    u = check_last_dim(u, 3, "u")
    k = params.lumped
    vd = _NP["vdot"](
        p[..., 3], v[..., 0], v[..., 1], v[..., 2], v[..., 3], u[..., 0], u[..., 1], u[..., 2], k
    )
    return kinematics_rhs(p, v), np.stack(np.broadcast_arrays(*vd), -1)


def rhs(p, v, tau, params: CMDParams):
    """(p_dot, v_dot) for wheel torques ``tau`` of shape (..., n_w) (eq 27).

    ``params`` may be a :class:`cmd_env.model.params.CMDParamsBatch` for states (N, 4)."""
    tau = check_last_dim(tau, params.n_w, "tau")
    if isinstance(params, CMDParamsBatch):
        u = params.body_inputs(tau)
    else:
        u = tau @ params.Lambda.T
    return rhs_u(p, v, u, params)


def mass_matrix(p, params: CMDParams) -> np.ndarray:
    """M(p) (..., 4, 4), symmetric positive definite."""
    p = check_last_dim(p, 4, "p")
    return _assemble(_NP["mass_matrix"](p[..., 3], params.lumped), p.shape[:-1])


def coriolis_matrix(p, v, params: CMDParams) -> np.ndarray:
    """C(p, v) (..., 4, 4) with ``M_dot - 2 C`` skew-symmetric."""
    p, v = _pv(p, v)
    shape = np.broadcast_shapes(p.shape[:-1], v.shape[:-1])
    e = _NP["coriolis_matrix"](p[..., 3], v[..., 0], v[..., 1], v[..., 2], v[..., 3], params.lumped)
    return _assemble(e, shape)


def gravity(p, params: CMDParams) -> np.ndarray:
    """G(p) (..., 4)."""
    p = check_last_dim(p, 4, "p")
    g = _NP["gravity"](p[..., 3], params.lumped)
    out = np.zeros(p.shape)
    for i, e in enumerate(g):
        out[..., i] = e
    return out


def friction_matrix(params: CMDParams) -> np.ndarray:
    """F (4, 4), constant: the generalised friction force is ``F v``."""
    return np.array(_NP["friction_matrix"](params.lumped), dtype=float).reshape(4, 4)


def input_matrix(params: CMDParams) -> np.ndarray:
    """B (4, n_w) of eq (26)."""
    return params.B


def energy(p, v, params: CMDParams) -> np.ndarray:
    """Total mechanical energy ``T + m_p g h cos(theta_p)`` [J]."""
    p, v = _pv(p, v)
    (e,) = _NP["energy"](p[..., 3], v[..., 0], v[..., 1], v[..., 2], v[..., 3], params.lumped)
    return np.asarray(e, dtype=float) * np.ones(np.broadcast_shapes(p.shape[:-1], v.shape[:-1]))


def drift_and_input(p, v, params: CMDParams):
    """Input-affine form (eq 33) of the velocity dynamics: ``v_dot = f + G u``.

    Returns ``f`` (..., 4) and ``G = M^-1 B_hat`` (..., 4, 3). Exact, since ``v_dot`` is affine
    in ``u``. Complex inputs give complex outputs (complex-step differentiation).
    """
    p, v = _pv(p, v)
    shape = np.broadcast_shapes(p.shape[:-1], v.shape[:-1])
    if _fast.AVAILABLE and p.dtype.kind == v.dtype.kind == "f":
        # the same generated vdot, compiled (cmd_env.model._fast.drift_input); same formula
        th = np.ascontiguousarray(np.broadcast_to(p[..., 3], shape), dtype=float).reshape(-1)
        V = np.ascontiguousarray(np.broadcast_to(v, shape + (4,)), dtype=float).reshape(-1, 4)
        if isinstance(params, CMDParamsBatch):
            K = params.lumped_array
            if K.shape[0] != th.shape[0]:
                raise StateShapeError(f"a CMDParamsBatch of {K.shape[0]} sets needs {K.shape[0]} states; got {shape}")
        else:
            K = np.array([params.lumped], dtype=float)
        f = np.empty((th.shape[0], 4))
        Gm = np.empty((th.shape[0], 4, 3))
        _fast.drift_input(th, V, K, f, Gm)
        return f.reshape(shape + (4,)), Gm.reshape(shape + (4, 3))
    k = params.lumped
    args = (p[..., 3], v[..., 0], v[..., 1], v[..., 2], v[..., 3])
    f = np.stack(np.broadcast_arrays(*_NP["vdot"](*args, 0.0, 0.0, 0.0, k)), -1)
    Gm = np.empty(shape + (4, 3), dtype=np.result_type(p, v))
    for j in range(3):
        e = [0.0, 0.0, 0.0]
        e[j] = 1.0
        Gm[..., :, j] = np.stack(np.broadcast_arrays(*_NP["vdot"](*args, *e, k)), -1) - f
    return np.broadcast_to(f, shape + (4,)).copy(), Gm


def inverse_dynamics(p, v, v_dot, params: CMDParams) -> np.ndarray:
    """Generalised force ``M v_dot + C v + G - F v`` (..., 4): equals ``B tau`` on the model."""
    p, v = _pv(p, v)
    v_dot = check_last_dim(v_dot, 4, "v_dot")
    M = mass_matrix(p, params)
    C = coriolis_matrix(p, v, params)
    F = friction_matrix(params)
    return (
        np.einsum("...ij,...j->...i", M, v_dot)
        + np.einsum("...ij,...j->...i", C, v)
        + gravity(p, params)
        - v @ F.T
    )


# ----------------------------------------------------------------------------- scalar path
def scalar_rhs_u(p, v, u, k):
    """Single-state rhs on Python floats: ``p``, ``v`` sequences of 4, ``u`` of 3.

    Returns two 4-tuples of floats. Used by :func:`cmd_env.model.integrate.rk4_step` for
    unbatched states (no numpy overhead).
    """
    phi = p[2]
    c, s = math.cos(phi), math.sin(phi)
    vx, vy, dphi, dth = v
    vd = _SC["vdot"](p[3], vx, vy, dphi, dth, u[0], u[1], u[2], k)
    return (c * vx - s * vy, s * vx + c * vy, dphi, dth), vd
