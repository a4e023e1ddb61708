"""LQR baseline on the upright linearisation: body-velocity tracking with a balance loop.

The linearisation ``(A, B)`` of :func:`cmd_env.model.linearize` (input ``u = Lambda tau``) is
reduced to the states ``xi = (theta_p, v_x, v_y, phi_dot, theta_p_dot)`` (position and heading
do not enter the velocity dynamics at rest). ``K`` is python-control's ``lqr(A_r, B_r, Q, R)``.
For a reference ``(v_xr, v_yr, phi_dot_r)`` the feed-forward ``(xi_ref, u_ref)`` is the exact
steady state of the nonlinear model (default; lean ``f^-1_vy,ss(0)`` and the PFL input at
``w = 0``) or of the linear model (``feedforward="linear"``; it misses the ``v_x phi_dot``
coupling and leaves a large steady-state error when translating and turning). The control is
``u = u_ref - K (xi - xi_ref)``, ``tau = Lambda^+ u`` (or eq 29's QP).

Deliberately simple: one fixed gain from the upright linearisation, no constraint handling (a
reference point for RL, not a rival of the backstepping laws).
"""

from __future__ import annotations

import numpy as np

from baselines.config import LQRGains
from cmd_env.allocation import allocate_qp
from cmd_env.errors import MissingDependencyError, ParameterError, StateShapeError
from cmd_env.model import linearize
from cmd_env.model.params import CMDParams

IDX = (3, 4, 5, 6, 7)  # theta_p, v_x, v_y, phi_dot, theta_p_dot in x = [p, v]


def reduced_linearisation(params: CMDParams):
    """``(A_r 5x5, B_r 5x3)`` on ``(theta_p, v_x, v_y, phi_dot, theta_p_dot)``."""
    A, B = linearize(params)
    ix = np.array(IDX)
    return A[np.ix_(ix, ix)], B[ix, :]


class LQRController:
    """``u = u_ref - K (xi - xi_ref)`` with ``K`` from ``control.lqr``.

    Attributes: ``K`` (3x5), ``P`` (5x5, the Riccati solution: the cost-to-go of the linear
    closed loop is ``xi0^T P xi0``), ``Q``, ``R``, ``A_r``, ``B_r``.
    """

    reference_names = ("v_xr [m/s]", "v_yr [m/s]", "phi_dot_r [rad/s]")

    def __init__(self, params: CMDParams, gains: LQRGains | None = None, reference=(0.0, 0.0, 0.0),
                 feedforward: str = "nonlinear"):
        try:
            import control
        except ImportError:  # pragma: no cover
            raise MissingDependencyError("control", purpose="the LQR baseline") from None
        if feedforward not in ("nonlinear", "linear"):
            raise ParameterError("feedforward", feedforward, "'nonlinear' or 'linear'")
        self.feedforward = feedforward
        self.params = params
        self.gains = g = gains or LQRGains()
        self.dt = float(g.dt)
        self.n_w = params.n_w
        self.A_r, self.B_r = reduced_linearisation(params)
        self.Q = np.diag([g.q_theta, g.q_vx, g.q_vy, g.q_phidot, g.q_thetadot])
        self.R = np.diag([g.r_u1, g.r_u2, g.r_u3])
        K, P, _ = control.lqr(self.A_r, self.B_r, self.Q, self.R)
        self.K = np.asarray(K, dtype=float)
        self.P = np.asarray(P, dtype=float)
        self._Lp = params.Lambda_pinv
        self.diagnostics = {"steps": 0}
        self.last = {}
        self.set_reference(reference)

    def steady_state(self, reference):
        """``(xi_ref, u_ref)`` holding ``reference``: an exact equilibrium of the nonlinear
        model (``feedforward="nonlinear"``: lean from ``f^-1_vy,ss(0)``, input from the PFL with
        ``w = 0``) or of the linear model (``"linear"``, least squares)."""
        vxr, vyr, dphir = (float(a) for a in reference)
        if self.feedforward == "nonlinear":
            from cmd_env.analysis.steady_state import theta_ss
            from cmd_env.pfl import pfl_u

            th = theta_ss(0.0, vxr, vyr, dphir, self.params, bound=self.gains.theta_ref_bound)
            u = pfl_u(np.array([0.0, 0.0, 0.0, th]), np.array([vxr, vyr, dphir, 0.0]), np.zeros(3), self.params)
            return np.array([th, vxr, vyr, dphir, 0.0]), np.asarray(u, dtype=float)
        # unknowns (theta, u1, u2, u3): A_r[:, 0] theta + B_r u = -A_r[:, 1:4] (v_xr, v_yr, phi_dot_r)
        M = np.hstack([self.A_r[:, :1], self.B_r])
        rhs = -self.A_r[:, 1:4] @ np.array([vxr, vyr, dphir])
        sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        res = np.max(np.abs(M @ sol - rhs))
        if res > 1e-9 * max(1.0, np.max(np.abs(rhs))):  # pragma: no cover - full rank for CMDs
            raise ParameterError("reference", reference, "a velocity the linear model can hold")
        xi = np.array([sol[0], vxr, vyr, dphir, 0.0])
        return xi, sol[1:]

    def set_reference(self, reference):
        r = np.asarray(reference, dtype=float).reshape(-1)
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise ParameterError("reference", reference, f"3 finite numbers {self.reference_names}")
        self.reference = tuple(float(a) for a in r)
        self.xi_ref, self.u_ref = self.steady_state(self.reference)

    def reset(self, state=None):
        self.diagnostics = {"steps": 0}

    def u(self, state) -> np.ndarray:
        try:
            x = np.asarray(state, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise StateShapeError(f"state must be 8 finite numbers [p (4), v (4)]; got {state!r}") from None
        if x.shape != (8,) or not np.all(np.isfinite(x)):
            raise StateShapeError(f"state must be 8 finite numbers [p (4), v (4)]; got shape {x.shape}: {state!r}")
        xi = x[list(IDX)]
        return self.u_ref - self.K @ (xi - self.xi_ref)

    def control(self, state, reference=None, t=None):
        if reference is not None and tuple(float(a) for a in reference) != self.reference:
            self.set_reference(reference)
        u = self.u(state)
        if self.gains.tau_bar is None:
            tau = self._Lp @ u
        else:
            tau = allocate_qp(u, self.params, self.gains.tau_bar)
        self.last = dict(u=tuple(u), theta_pr=self.xi_ref[0])
        self.diagnostics["steps"] += 1
        return list(tau)

    def __call__(self, state, reference=None, t=None):
        return self.control(state, reference, t)


def lqr_cost(A, B, K, Q, R, x0, t_end: float = 30.0) -> float:
    """``int_0^t_end x^T Q x + u^T R u dt`` along ``x_dot = (A - B K) x``, ``u = -K x``,
    by numerical integration (scipy ``solve_ivp``, tight tolerances) -- a check of ``x0^T P x0``
    independent of the Riccati solver."""
    from scipy.integrate import solve_ivp

    Acl = A - B @ K
    W = Q + K.T @ R @ K
    n = A.shape[0]

    def f(t, y):
        x = y[:n]
        return np.concatenate([Acl @ x, [x @ W @ x]])

    sol = solve_ivp(f, (0.0, t_end), np.concatenate([np.asarray(x0, float), [0.0]]), rtol=1e-12,
                    atol=1e-14, method="DOP853")
    return float(sol.y[-1, -1])


__all__ = ["LQRController", "lqr_cost", "reduced_linearisation"]
