"""Torque allocation ``u -> tau`` (paper section III, after eq 28).

* :func:`min_norm`: ``tau = Lambda^+ u``, the minimum of ``sum tau_i^2`` subject to
  ``Lambda tau = u`` (batched).
* :func:`allocate_qp`: the torque-limited quadratic program of eq (29)
  ``min ||tau||^2  s.t.  Lambda tau = u,  |tau_i| <= tau_bar`` (qpsolvers, solver ``daqp``).
  When the bound is inactive the QP's solution is ``Lambda^+ u`` and it is returned without
  calling the solver.
* :func:`min_feasible_tau_bar`: the smallest ``tau_bar`` for which eq (29) is feasible, i.e.
  ``min ||tau||_inf s.t. Lambda tau = u`` -- a small linear program (scipy ``linprog``).

Infeasible requests raise :class:`cmd_env.errors.InfeasibleError` naming ``u``, ``tau_bar``
and the smallest feasible ``tau_bar``.
"""

from __future__ import annotations

import numpy as np

from cmd_env.errors import ConvergenceError, InfeasibleError, MissingDependencyError, ParameterError
from cmd_env.model.params import CMDParams
from cmd_env.model.validation import check_last_dim

__all__ = ["allocate", "allocate_qp", "min_feasible_tau_bar", "min_norm"]

#: slack allowed on the bound and the equality when checking a solver's answer
FEAS_TOL = 1e-9


def min_norm(u, params: CMDParams) -> np.ndarray:
    """``tau = Lambda^+ u`` (..., n_w) for ``u`` (..., 3)."""
    u = check_last_dim(u, 3, "u")
    return u @ params.Lambda_pinv.T


def min_feasible_tau_bar(u, params: CMDParams) -> float:
    """``min ||tau||_inf`` subject to ``Lambda tau = u`` (linear program in ``(tau, t)``)."""
    from scipy.optimize import linprog

    u = np.asarray(check_last_dim(u, 3, "u"), dtype=float)
    if u.ndim != 1:
        raise ParameterError("u", u.shape, "a single input of shape (3,)")
    n = params.n_w
    c = np.zeros(n + 1)
    c[-1] = 1.0
    I = np.eye(n)
    A_ub = np.block([[I, -np.ones((n, 1))], [-I, -np.ones((n, 1))]])
    b_ub = np.zeros(2 * n)
    A_eq = np.hstack([params.Lambda, np.zeros((3, 1))])
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=u, bounds=[(None, None)] * n + [(0, None)],
                  method="highs")
    if res.status != 0:  # pragma: no cover - Lambda has full row rank, so always feasible
        raise ConvergenceError(f"linprog failed for u={u.tolist()}: {res.message}")
    return float(res.x[-1])


def _check_tau_bar(tau_bar):
    try:
        tb = float(tau_bar)
    except (TypeError, ValueError):
        raise ParameterError("tau_bar", tau_bar, "a finite float > 0 [N m]") from None
    if not (np.isfinite(tb) and tb > 0):
        raise ParameterError("tau_bar", tau_bar, "a finite float > 0 [N m]")
    return tb


def allocate_qp(u, params: CMDParams, tau_bar: float | None = None, solver: str = "daqp") -> np.ndarray:
    """Solve eq (29) for one ``u`` (3,) or a batch (..., 3); ``tau_bar`` defaults to ``params.tau_max``.

    Raises :class:`InfeasibleError` when no ``|tau_i| <= tau_bar`` realises ``u`` (the message
    gives the smallest feasible ``tau_bar``), :class:`ConvergenceError` when the solver fails on
    a feasible problem.
    """
    u = check_last_dim(u, 3, "u")
    if not np.all(np.isfinite(u)):
        raise InfeasibleError(f"u must be finite; got u={u.tolist()}")
    tb = _check_tau_bar(params.tau_max if tau_bar is None else tau_bar)
    if u.ndim > 1:
        flat = u.reshape(-1, 3)
        out = np.stack([allocate_qp(ui, params, tb, solver) for ui in flat])
        return out.reshape(u.shape[:-1] + (params.n_w,))
    tau0 = params.Lambda_pinv @ u
    if np.max(np.abs(tau0)) <= tb:
        return tau0  # bound inactive: the unconstrained minimiser is the QP's solution
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover
        raise MissingDependencyError("qpsolvers[daqp]", purpose="the torque-limited allocation (eq 29)")
    tmin = min_feasible_tau_bar(u, params)
    if tmin > tb * (1 + 1e-12):
        raise InfeasibleError(
            f"u={np.array2string(u, precision=6)} cannot be realised with |tau_i| <= tau_bar={tb:g} N m: "
            f"the smallest feasible tau_bar is {tmin:.6g} N m (min ||tau||_inf s.t. Lambda tau = u); "
            "raise tau_bar or request a smaller u"
        )
    n = params.n_w
    # fresh writable copies: daqp rejects read-only buffers (the cached params arrays are)
    x = qpsolvers.solve_qp(
        np.eye(n), np.zeros(n), A=np.array(params.Lambda, dtype=float), b=np.array(u, dtype=float),
        lb=-tb * np.ones(n), ub=tb * np.ones(n), solver=solver,
    )
    if x is None:
        raise ConvergenceError(
            f"QP solver {solver!r} returned no solution for u={u.tolist()}, tau_bar={tb:g} "
            f"(feasible: smallest tau_bar {tmin:.6g})"
        )
    x = np.asarray(x, dtype=float)
    if np.max(np.abs(params.Lambda @ x - u)) > FEAS_TOL * max(1.0, np.max(np.abs(u))) or np.max(np.abs(x)) > tb + FEAS_TOL:
        raise ConvergenceError(
            f"QP solver {solver!r} answer violates the constraints for u={u.tolist()}, tau_bar={tb:g}"
        )
    return x


def allocate(u, params: CMDParams, tau_bar: float | None = None) -> np.ndarray:
    """``Lambda^+ u`` when ``tau_bar is None``, else the QP of eq (29)."""
    if tau_bar is None:
        return min_norm(u, params)
    return allocate_qp(u, params, tau_bar)
