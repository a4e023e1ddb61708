"""Symbolic derivation of the reduced CMD model, eq (26), from first principles (sympy).

This module is the single source of the equations of motion. It is *not* imported by
``import cmd_env``; ``scripts/generate_model.py`` turns it into plain numpy code
(``cmd_env/model/_generated.py``, checked in) and a test regenerates and compares.

Route (the paper's Lagrange-multiplier route, section III):

1. Generalised coordinates of each rigid body: the pendulum uses ``q = (x, y, phi, theta_p)``;
   wheel ``i`` uses ``q = (x, y, phi, theta_p, theta_i)`` (rollers are massless, so their
   coordinates carry no kinetic energy).
2. Kinetic energy written in inertial velocities ``(x_dot, y_dot)``, with the *correct* pendulum
   energy ``1/2 m_p |v_cm|^2 + 1/2 omega^T I_cm omega`` (the paper's eqs 12-18 add the parallel
   axis term to the inertia *and* keep ``omega x h p_z`` in ``v_p``, which would count
   ``m_p h^2`` twice).
3. The no-slip constraints give ``q_dot = Phi(q) v``; ``M = Phi^T M_q Phi`` and
   ``C = Phi^T (M_q Phi_dot + C_q Phi)`` with ``C_q`` from the Christoffel symbols of the
   first kind, ``c_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) q_dot_k`` (the paper's
   eq 25 differentiates by velocities, a misprint). This ``C`` keeps ``M_dot - 2C`` skew.
4. Friction, three variants (``CMDParams.friction``):
   ``"rayleigh"`` (default) -- a Rayleigh dissipation function of the joint rates
   ``D = 1/2 sum k_vw (th_i - th_p)^2 + k_rw th_i^2 + k_vr Om_i^2``; ``F = -d2D/dv2`` is
   symmetric negative semidefinite, so friction never adds energy;
   ``"eq23"`` -- the generalised forces of eqs (22)-(23) as printed, projected through the full
   ``Phi`` (rollers included). They add the roller-friction reaction on the wheel and the axial
   force on the body on top of the roller term, which projected through ``Phi`` already carries
   that reaction: it is counted twice, and ``F`` is not symmetric;
   ``"author"`` -- eq (23) projected without the roller coordinates (reactions kept, the roller's
   own term dropped). It reproduces the author's published trajectories exactly (README).
5. The input matrix from the virtual power of the motor torques, ``B = Phi^T Q_tau``.

Every body's contribution is additive, so the total model is the pendulum part plus a sum of
per-wheel parts; the per-wheel parts are constant in ``p`` (their ``C`` is linear in ``v``),
so the generated code sums them over the wheels once per parameter set. That is what makes the
derivation valid for any ``n_w >= 3`` and any ``alpha_i``, ``l_i``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

# ----------------------------------------------------------------------------- symbols
x, y, phi, th, thw, Om = sp.symbols("x y phi theta_p theta_w Omega", real=True)
xd, yd, phid, thd, thwd, Omd = sp.symbols("xd yd phid thd thwd Omd", real=True)
vx, vy, dphi, dth = sp.symbols("v_x v_y dphi dth", real=True)
V = sp.Matrix([vx, vy, dphi, dth])

m_p, h, Ipx, Ipy, Ipz, g = sp.symbols("m_p h I_px I_py I_pz g", real=True)
r_w, m_w, I_wx, I_wyz, r_r = sp.symbols("r_w m_w I_wx I_wyz r_r", positive=True)
k_vw, k_rw, k_vr = sp.symbols("k_vw k_rw k_vr", nonnegative=True)
alpha, l = sp.symbols("alpha l", real=True)

BODY_CONSTANTS = (m_p, h, Ipx, Ipy, Ipz, g, r_w)
WHEEL_CONSTANTS = (m_w, I_wx, I_wyz, r_r, k_vw, k_rw, k_vr)


def _rot_z(a):
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def _christoffel_C(Mq: sp.Matrix, q: list, qd: list) -> sp.Matrix:
    n = len(q)
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(
                sp.Rational(1, 2)
                * (sp.diff(Mq[i, j], q[k]) + sp.diff(Mq[i, k], q[j]) - sp.diff(Mq[j, k], q[i]))
                * qd[k]
                for k in range(n)
            )
    return C


def _project(T, U, q, qd, Phi):
    """Reduced (M, C, G) of one body from its kinetic/potential energy and q_dot = Phi v."""
    Mq = sp.hessian(T, qd)
    Cq = _christoffel_C(Mq, q, qd)
    Gq = sp.Matrix([sp.diff(U, qi) for qi in q])
    qd_of_v = Phi * V
    sub = dict(zip(qd, qd_of_v))
    Phid = sp.zeros(*Phi.shape)
    for k, qk in enumerate(q):
        Phid += sp.diff(Phi, qk) * qd_of_v[k]
    M = sp.simplify(Phi.T * Mq * Phi)
    C = sp.simplify((Phi.T * (Mq * Phid + Cq.subs(sub) * Phi)))
    G = sp.simplify(Phi.T * Gq)
    T_v = sp.simplify(T.subs(sub))
    return M, C, G, T_v


def wheel_rate_row():
    """d theta_i / d v for one wheel: ``-(cot(alpha), 1, l, 0) / r_w`` (see params docstring)."""
    return sp.Matrix([[-sp.cot(alpha) / r_w, -1 / r_w, -l / r_w, 0]])


def roller_rate_row():
    """d Omega_i / d v for one wheel: ``(1 / (r_r sin(alpha)), 0, 0, 0)``."""
    return sp.Matrix([[1 / (r_r * sp.sin(alpha)), 0, 0, 0]])


@dataclass(frozen=True)
class BodyPart:
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    T: sp.Expr
    U: sp.Expr


@dataclass(frozen=True)
class WheelPart:
    M: sp.Matrix
    C: sp.Matrix  # linear in V
    F_rayleigh: sp.Matrix
    F_eq23: sp.Matrix
    F_author: sp.Matrix
    B: sp.Matrix  # 4 x 1, input column of this wheel's torque
    T: sp.Expr


@lru_cache(maxsize=None)
def pendulum_part() -> BodyPart:
    q = [x, y, phi, th]
    qd = [xd, yd, phid, thd]
    R = _rot_z(phi)
    vb = R.T * sp.Matrix([xd, yd, 0])  # velocity of B in B
    s, c = sp.sin(th), sp.cos(th)
    omega_B = sp.Matrix([thd, 0, phid])  # pendulum angular velocity in B
    r_cm = sp.Matrix([0, -h * s, h * c])  # CoM in B (P = B rotated by theta_p about b_x)
    v_cm = vb + omega_B.cross(r_cm)
    # angular velocity in the pendulum frame: Rx(theta)^T omega_B
    Rx = sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])
    omega_P = Rx.T * omega_B
    T = sp.Rational(1, 2) * m_p * (v_cm.T * v_cm)[0] + sp.Rational(1, 2) * (
        Ipx * omega_P[0] ** 2 + Ipy * omega_P[1] ** 2 + Ipz * omega_P[2] ** 2
    )
    U = m_p * g * h * c
    Phi = sp.diag(R[:2, :2], sp.eye(2))
    M, C, G, T_v = _project(T, U, q, qd, Phi)
    return BodyPart(M=M, C=C, G=G, T=T_v, U=U)


@lru_cache(maxsize=None)
def wheel_part() -> WheelPart:
    q = [x, y, phi, th, thw]
    qd = [xd, yd, phid, thd, thwd]
    R = _rot_z(phi)
    vb = R.T * sp.Matrix([xd, yd, 0])
    v_w = vb + sp.Matrix([0, 0, phid]).cross(sp.Matrix([l, 0, 0]))
    # wheel angular velocity in its own frame: (theta_w_dot, phi_dot sin, phi_dot cos);
    # I_wy = I_wz = I_wyz, so the rotational energy does not depend on theta_w
    T = sp.Rational(1, 2) * m_w * (v_w.T * v_w)[0] + sp.Rational(1, 2) * (
        I_wx * thwd**2 + I_wyz * phid**2
    )
    J = wheel_rate_row()
    Phi = sp.diag(R[:2, :2], sp.eye(2)).col_join(J)
    M, C, _, T_v = _project(T, sp.S(0), q, qd, Phi)

    # --- friction -------------------------------------------------------------
    thw_v = (J * V)[0]
    Om_v = (roller_rate_row() * V)[0]
    D = sp.Rational(1, 2) * (k_vw * (thw_v - dth) ** 2 + k_rw * thw_v**2 + k_vr * Om_v**2)
    F_rayleigh = -sp.hessian(D, list(V))
    # eqs (22)-(23) as printed, on q_full = (x, y, phi, theta_p, theta_w, Omega)
    f_axial = k_vr * Om_v * sp.sin(alpha) / (r_r - r_w)  # eq (22), force along b_x
    Qf_xy = R[:2, :2] * sp.Matrix([f_axial, 0])
    Qf = sp.Matrix(
        [
            Qf_xy[0],
            Qf_xy[1],
            0,
            k_vw * (thw_v - dth),
            -k_rw * thw_v + k_vw * (dth - thw_v) + k_vr * sp.cos(alpha) * Om_v,
            -k_vr * Om_v,
        ]
    )
    Phi_full = Phi.col_join(roller_rate_row())
    F_eq23 = sp.simplify((Phi_full.T * Qf).jacobian(list(V)))
    # the author's model (identified from the author's trajectories, see README): eq (23)
    # projected without the roller coordinates, i.e. the reactions are kept and the roller's
    # own -k_vr Omega_dot term is dropped
    F_author = sp.simplify((Phi.T * Qf[:5, :]).jacobian(list(V)))

    # --- input: virtual power of tau on (theta_w_dot - theta_p_dot) -------------------
    Qtau = sp.Matrix([0, 0, 0, -1, 1])
    B = sp.simplify(Phi.T * Qtau)
    return WheelPart(
        M=M,
        C=C,
        F_rayleigh=sp.simplify(F_rayleigh),
        F_eq23=F_eq23,
        F_author=F_author,
        B=B,
        T=T_v,
    )


# ----------------------------------------------------------------------------- assembly
def wheel_sum_symbols():
    """Symbols for the wheel sums: MW[j][k], CW[m][j][k] (coefficient of v_m), FW[j][k].

    Only entries that are not identically zero for a single wheel get a symbol.
    """
    wp = wheel_part()
    MW = sp.zeros(4, 4)
    CW = [sp.zeros(4, 4) for _ in range(4)]
    FW = sp.zeros(4, 4)
    entries = {}  # symbol -> (kind, per-wheel expression) or ("F", {friction model: expr})
    for j in range(4):
        for k in range(4):
            e = sp.simplify(wp.M[j, k])
            if e != 0:
                if k < j:
                    MW[j, k] = MW[k, j]
                else:
                    s = sp.Symbol(f"MW{j}{k}")
                    MW[j, k] = s
                    entries[s] = ("M", e)
            for m in range(4):
                e = sp.simplify(sp.diff(wp.C[j, k], V[m]))
                if e != 0:
                    s = sp.Symbol(f"CW{m}{j}{k}")
                    CW[m][j, k] = s
                    entries[s] = ("C", e)
            fs = {
                "rayleigh": sp.simplify(wp.F_rayleigh[j, k]),
                "eq23": sp.simplify(wp.F_eq23[j, k]),
                "author": sp.simplify(wp.F_author[j, k]),
            }
            if any(e != 0 for e in fs.values()):
                s = sp.Symbol(f"FW{j}{k}")
                FW[j, k] = s
                entries[s] = ("F", fs)
    return MW, CW, FW, entries


@lru_cache(maxsize=None)
def assembled():
    """Total model in terms of the body constants and the wheel-sum symbols.

    Returns a dict with sympy objects: M, C, G, F (4x4 / 4), T (kinetic energy), U, and the
    wheel-sum table ``entries``.
    """
    bp = pendulum_part()
    MW, CW, FW, entries = wheel_sum_symbols()
    M = bp.M + MW
    C = bp.C + sum((CW[m] * V[m] for m in range(4)), sp.zeros(4, 4))
    # kinetic energy of the wheels: 1/2 v^T MW v (their M is constant in p)
    T = bp.T + sp.Rational(1, 2) * (V.T * MW * V)[0]
    return dict(M=M, C=C, G=bp.G, F=FW, T=T, U=bp.U, entries=entries)


def single_wheel_input_column() -> sp.Matrix:
    return wheel_part().B
