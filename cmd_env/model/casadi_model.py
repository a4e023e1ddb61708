"""The analytic model under CasADi symbols: the generated kernels re-bound to ``casadi.sin/cos``.

No second copy of the equations: :func:`cmd_env.model._generated.instantiate` re-binds the very
code objects of the generated kernels (``vdot`` of eq 28, the same source ``rhs`` runs) to
CasADi's ``sin``/``cos``, exactly as ``cmd_env.analysis.accessibility`` does with sympy's. The
kinematics ``p_dot = Psi(p) v`` is :func:`cmd_env.model.kinematics.body_to_inertial`, re-bound
the same way. ``u = Lambda tau`` uses ``params.Lambda``. A test checks the CasADi functions
against :func:`cmd_env.model.rhs` and :func:`cmd_env.model.rk4_step` to 1e-10.

CasADi is imported lazily (this module is not imported by ``cmd_env.model``); a missing
CasADi raises :class:`cmd_env.errors.MissingDependencyError` with the pip command.

State ``x = [p, v] = [x, y, phi, theta_p, v_x, v_y, phi_dot, theta_p_dot]`` (8), input wheel
torques ``tau`` (n_w) or body inputs ``u`` (3).
"""

from __future__ import annotations

import types

from cmd_env.errors import MissingDependencyError
from cmd_env.model import _generated as gen
from cmd_env.model import kinematics as _kin
from cmd_env.model.params import CMDParams


def _ca():
    try:
        import casadi
    except ImportError:  # pragma: no cover - casadi is a dependency
        raise MissingDependencyError("casadi", purpose="the CasADi model and the MPC baseline") from None
    return casadi


def kernels():
    """The generated kernels (``vdot``, ``mass_matrix``, ...) bound to ``casadi.sin/cos``."""
    ca = _ca()
    return gen.instantiate(ca.sin, ca.cos)


def _body_to_inertial():
    ca = _ca()
    f = _kin.body_to_inertial
    g = dict(f.__globals__, np=types.SimpleNamespace(cos=ca.cos, sin=ca.sin))
    return types.FunctionType(f.__code__, g, f.__name__)


def state_derivative_u(x, u, params: CMDParams):
    """Symbolic ``x_dot`` (CasADi expression, 8x1) for body inputs ``u`` (3) at state ``x`` (8)."""
    ca = _ca()
    vd = kernels()["vdot"](x[3], x[4], x[5], x[6], x[7], u[0], u[1], u[2], params.lumped)
    xd, yd = _body_to_inertial()(x[2], x[4], x[5])
    return ca.vertcat(xd, yd, x[6], x[7], *vd)


def rhs_function(params: CMDParams, sym: str = "SX"):
    """CasADi ``Function('rhs', [x (8), tau (n_w)], [x_dot (8)])`` of eq (27)."""
    ca = _ca()
    S = getattr(ca, sym)
    x = S.sym("x", 8)
    tau = S.sym("tau", params.n_w)
    u = ca.mtimes(ca.DM(params.Lambda), tau)
    return ca.Function("rhs", [x, tau], [state_derivative_u(x, u, params)], ["x", "tau"], ["x_dot"])


def rk4_function(f, dt: float, substeps: int = 1, name: str = "rk4"):
    """``Function(name, [x, tau], [x_next])``: ``substeps`` RK4 steps of ``dt / substeps`` of
    ``x_dot = f(x, tau)`` with ``tau`` held (the scheme of :func:`cmd_env.model.rk4_step`)."""
    ca = _ca()
    nx, nu = f.size1_in(0), f.size1_in(1)
    sym = ca.SX if f.is_a("SXFunction") else ca.MX
    x0 = sym.sym("x", nx)
    tau = sym.sym("tau", nu)
    h = dt / substeps
    x = x0
    for _ in range(int(substeps)):
        k1 = f(x, tau)
        k2 = f(x + (h / 2) * k1, tau)
        k3 = f(x + (h / 2) * k2, tau)
        k4 = f(x + h * k3, tau)
        x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [x0, tau], [x], ["x", "tau"], ["x_next"])


__all__ = ["kernels", "rhs_function", "rk4_function", "state_derivative_u"]
