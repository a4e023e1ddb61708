"""Steady-state lean angles: ``f_vy,ss``, its pitch derivative, and its inverse (eqs 77-80).

``f_vy,ss(theta_p, v_x, v_y, phi_dot)`` is the v_y acceleration under the partial feedback
linearisation with ``w = 0`` and ``theta_p_dot = 0`` -- :func:`cmd_env.pfl.f_vy` evaluated
there, never retyped. Its derivative ``d f_vy,ss / d theta_p`` is computed by complex-step
differentiation through the same model functions: ``imag(f(theta + i h)) / h`` with
``h = 1e-30`` has no subtractive cancellation, so it is the analytic Jacobian to machine
precision (no finite-difference truncation, no second hand-typed formula).

The inverse ``theta_p = f_vy,ss^-1(v_y_dot)`` is found by Newton-Raphson with that Jacobian,
restricted to ``|theta_p| <= bound`` (default ``pi/2``):

* existence is checked with the sign condition of eqs (79)-(80): ``f_vy,ss(-bound) - target``
  and ``f_vy,ss(+bound) - target`` must not have the same sign, else
  :class:`cmd_env.errors.InfeasibleError` (the attribute ``saturated_theta`` gives the bound
  on the side the root lies beyond);
* the batched solver safeguards Newton with bisection inside the bracket; the scalar fast path
  (:func:`newton_theta_ss`) runs plain Newton from a warm start and falls back to the
  safeguarded solver when a step leaves the bound or stalls;
* failure to converge raises :class:`cmd_env.errors.ConvergenceError`.

:func:`eq78_coefficients` extracts the coefficients of the paper's closed form (eq 78)
*numerically* from the model (evaluating ``f_vy`` at chosen states), so that they can be
compared with hand-derived formulas in the tests (two independent routes).
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.errors import ConvergenceError, InfeasibleError, ParameterError
from cmd_env.model.params import CMDParams
from cmd_env.pfl.core import f_vy
from cmd_env.model import _fast
from cmd_env.pfl.scalar import ScalarPFL, f_vy_complex, scalar_pfl

_H = 1e-30

__all__ = [
    "A_ss_section",
    "df_vy_ss_dtheta",
    "eq78_closed_form",
    "eq78_coefficients",
    "f_vy_ss",
    "newton_theta_ss",
    "solve_theta_ss",
    "theta_ss",
]


def _states(theta_p, v_x, v_y, phi_dot, theta_p_dot=0.0):
    arrs = np.broadcast_arrays(*(np.asarray(a) for a in (theta_p, v_x, v_y, phi_dot, theta_p_dot)))
    dtype = np.result_type(*arrs, float)
    shape = arrs[0].shape
    p = np.zeros(shape + (4,), dtype=dtype)
    v = np.zeros(shape + (4,), dtype=dtype)
    p[..., 3] = arrs[0]
    v[..., 0], v[..., 1], v[..., 2], v[..., 3] = arrs[1], arrs[2], arrs[3], arrs[4]
    return p, v


def _out(x):
    x = np.asarray(x)
    return float(x) if x.ndim == 0 else x


def f_vy_ss(theta_p, v_x, v_y, phi_dot, params: CMDParams):
    """v_y acceleration [m/s^2] with ``w = 0``, ``theta_p_dot = 0`` (eq 77); broadcast inputs."""
    p, v = _states(theta_p, v_x, v_y, phi_dot)
    return _out(f_vy(p, v, np.zeros(3), params))


def df_vy_ss_dtheta(theta_p, v_x, v_y, phi_dot, params: CMDParams):
    """``d f_vy,ss / d theta_p`` [m/s^2/rad] by complex step (exact to rounding)."""
    th = np.asarray(theta_p, dtype=float) + 1j * _H
    p, v = _states(th, v_x, v_y, phi_dot)
    return _out(f_vy(p, v, np.zeros(3), params).imag / _H)


def _check_bound(bound):
    try:
        b = float(bound)
    except (TypeError, ValueError):
        raise ParameterError("bound", bound, "a float in (0, pi/2] [rad]") from None
    if not (0 < b <= math.pi / 2 + 1e-12):
        raise ParameterError("bound", bound, "a float in (0, pi/2] [rad]")
    return b


def _infeasible_msg(target, vx, vy, dphi, b, flo, fhi):
    return (
        f"no theta_p in [-{b:.6g}, {b:.6g}] rad gives v_y_dot = {target:.6g} m/s^2 at v_x = {vx:.6g} "
        f"m/s, v_y = {vy:.6g} m/s, phi_dot = {dphi:.6g} rad/s: f_vy,ss(-bound) - target = {flo:.6g} "
        f"and f_vy,ss(+bound) - target = {fhi:.6g} have the same sign (eqs 79-80); reduce "
        "|v_x phi_dot|, |v_y| or the requested acceleration, or raise the lean bound"
    )


def solve_theta_ss(target, v_x, v_y, phi_dot, params: CMDParams, bound: float = math.pi / 2,
                   theta0=None, tol: float = 1e-12, max_iter: int = 100, infeasible: str = "raise"):
    """Batched ``theta_p = f_vy,ss^-1(target)`` within ``|theta_p| <= bound``.

    Safeguarded Newton (bisection fallback inside the sign bracket). ``infeasible="raise"``
    raises :class:`InfeasibleError` if any element has no root within the bound; ``"nan"``
    marks them NaN instead (used only by the plotting helper :func:`A_ss_section`).
    """
    b = _check_bound(bound)
    if infeasible not in ("raise", "nan"):
        raise ParameterError("infeasible", infeasible, "'raise' or 'nan'")
    tg, vx, vy, dp = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (target, v_x, v_y, phi_dot)))
    shape = tg.shape
    tg, vx, vy, dp = (a.ravel().copy() for a in (tg, vx, vy, dp))
    n = tg.size

    def F(th, idx):
        return np.asarray(f_vy_ss(th, vx[idx], vy[idx], dp[idx], params)).reshape(-1) - tg[idx]

    def dF(th, idx):
        return np.asarray(df_vy_ss_dtheta(th, vx[idx], vy[idx], dp[idx], params)).reshape(-1)

    allidx = np.arange(n)
    flo = F(np.full(n, -b), allidx)
    fhi = F(np.full(n, b), allidx)
    bad = (flo * fhi) > 0
    if np.any(bad) and infeasible == "raise":
        j = int(np.nonzero(bad)[0][0])
        err = InfeasibleError(
            _infeasible_msg(tg[j], vx[j], vy[j], dp[j], b, flo[j], fhi[j])
            + (f" ({int(bad.sum())} of {n} inputs infeasible)" if n > 1 else "")
        )
        err.saturated_theta = np.where(flo > 0, b, -b).reshape(shape) if n > 1 else (b if flo[j] > 0 else -b)
        raise err
    theta = np.zeros(n) if theta0 is None else np.clip(np.broadcast_to(np.asarray(theta0, float), shape).ravel(), -b, b)
    lo, hi = np.full(n, -b), np.full(n, b)
    Flo = flo.copy()
    done = bad.copy()
    # exact roots on the bound
    for edge, fe in ((-b, flo), (b, fhi)):
        hit = (~done) & (fe == 0)
        theta[hit] = edge
        done |= hit
    ftol = tol * max(1.0, params.g)
    for _ in range(int(max_iter)):
        idx = np.nonzero(~done)[0]
        if idx.size == 0:
            break
        th = theta[idx]
        z = np.asarray(f_vy_ss(th + 1j * _H, vx[idx], vy[idx], dp[idx], params)).reshape(-1)
        Fv = z.real - tg[idx]
        dFv = z.imag / _H
        conv = np.abs(Fv) <= ftol
        same = Fv * Flo[idx] > 0
        lo[idx] = np.where(same, th, lo[idx])
        Flo[idx] = np.where(same, Fv, Flo[idx])
        hi[idx] = np.where(same, hi[idx], th)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(dFv != 0, Fv / np.where(dFv != 0, dFv, 1.0), np.inf)
        new = th - step
        inside = np.isfinite(new) & (new > lo[idx]) & (new < hi[idx])
        new = np.where(inside, new, 0.5 * (lo[idx] + hi[idx]))
        small = np.abs(new - th) <= tol * max(1.0, b)
        theta[idx] = np.where(conv, th, new)
        done[idx] = conv | small
    if not np.all(done):
        j = int(np.nonzero(~done)[0][0])
        raise ConvergenceError(
            f"Newton-Raphson for f_vy,ss^-1 did not converge in {max_iter} iterations at v_x={vx[j]:.6g}, "
            f"v_y={vy[j]:.6g}, phi_dot={dp[j]:.6g}, target={tg[j]:.6g} (last theta={theta[j]:.6g})"
        )
    theta[bad] = np.nan
    return _out(theta.reshape(shape))


@_fast.jit
def _newton(target, vx, vy, dphi, bound, th, ftol, max_iter, xtol, k, n, thr):
    """The plain-Newton loop of :func:`newton_theta_ss` (compiled): ``(theta, dF, iterations,
    status)``, status 0 converged, 1 hand over to the safeguarded solver, 2 singular PFL."""
    zero = complex(0.0, 0.0)
    for it in range(1, max_iter + 1):
        z, ok = f_vy_complex(complex(th, _H), vx, vy, dphi, zero, zero, zero, zero, k, n, thr)
        if not ok:
            return th, 0.0, it, 2
        F = z.real - target
        dF = z.imag / _H
        if abs(F) <= ftol:
            return th, dF, it, 0
        if dF == 0.0:
            break
        new = th - F / dF
        if not -bound <= new <= bound:
            break
        if abs(new - th) <= xtol:
            # quadratic convergence: the error of ``new`` is O(step^2) ~ 1e-16 rad; the slope
            # returned is the one at the previous iterate (differs by O(step))
            return new, dF, it, 0
        th = new
    return th, 0.0, max_iter + 1, 1


def newton_theta_ss(target: float, vx: float, vy: float, dphi: float, sp: ScalarPFL,
                    bound: float = math.pi / 2, theta0: float = 0.0, tol: float = 1e-12,
                    max_iter: int = 8, xtol: float = 1e-8):
    """Scalar fast path: ``(theta_ss, d f_vy,ss/d theta at theta_ss, iterations)``.

    Plain Newton from ``theta0`` (a warm start, e.g. the previous control step's solution),
    each iteration one complex-step evaluation (value and derivative). It stops when
    ``|f - target| <= tol * g`` or when a Newton step is below ``xtol`` (the step's own error is
    then O(xtol^2)). The loop is compiled (:func:`_newton`, over the compiled
    :func:`cmd_env.pfl.scalar.f_vy_complex`). When a step leaves
    ``[-bound, bound]``, the derivative vanishes or ``max_iter`` is reached, the safeguarded
    batched solver takes over (it raises InfeasibleError / ConvergenceError as documented).
    """
    th = float(theta0)
    if not -bound <= th <= bound:
        th = 0.0
    ftol = tol * max(1.0, sp.params.g)
    th_n, dF, it, status = _newton(float(target), complex(vx), complex(vy), complex(dphi), float(bound), th, ftol,
                                   int(max_iter), float(xtol), sp.k, sp.n, sp.thr)
    if status == 0:
        return th_n, dF, it
    if status == 2:
        sp._singular()
    th = solve_theta_ss(target, vx, vy, dphi, sp.params, bound=bound, tol=tol)
    z = sp.f_vy(complex(th, _H), vx, vy, dphi, 0.0)
    return th, z.imag / _H, max_iter + 1


def theta_ss(target: float, v_x: float, v_y: float, phi_dot: float, params: CMDParams,
             bound: float = math.pi / 2, theta0: float = 0.0) -> float:
    """Scalar ``f_vy,ss^-1(target)`` [rad] (fast path of :func:`solve_theta_ss`)."""
    b = _check_bound(bound)
    return newton_theta_ss(float(target), float(v_x), float(v_y), float(phi_dot), scalar_pfl(params), b, theta0)[0]


def A_ss_section(vx_grid, phidot_grid, params: CMDParams, v_y: float = 0.0, v_y_dot: float = 0.0,
                 bound: float = math.pi / 2) -> np.ndarray:
    """``theta_p,ss`` over the grid ``(phidot_grid x vx_grid)`` (shape ``(len(phidot), len(vx))``).

    A cross-section of the steady-state set ``A_ss`` (paper Fig 4) at ``v_y``, ``v_y_dot``.
    PLOTTING HELPER ONLY: grid points outside the feasible set (no root within ``bound``) are
    NaN, so that a colour map leaves them blank. Use :func:`solve_theta_ss` for a checked value.
    """
    VX, PD = np.meshgrid(np.asarray(vx_grid, float), np.asarray(phidot_grid, float))
    return solve_theta_ss(v_y_dot, VX, v_y, PD, params, bound=bound, infeasible="nan")


# ------------------------------------------------------------------ eq (78) coefficients
def eq78_closed_form(coef: dict, theta_p, v_x, v_y, phi_dot, theta_p_dot=0.0, w3=0.0):
    """The paper's eq (78) with coefficients ``coef`` (keys a..i, and optionally ``k_vxphi``,
    the coefficient of ``-v_x phi_dot``, 1 in the paper)."""
    c = coef
    s, co = np.sin(theta_p), np.cos(theta_p)
    k1 = c.get("k_vxphi", 1.0)
    return (
        c["a"] * w3 - k1 * v_x * phi_dot - c["b"] * s * phi_dot**2
        + (c["c"] * w3 - c["d"] * v_y + s * (c["e"] * phi_dot**2 - c["f"] * theta_p_dot**2 - c["g"])
           + c["h"] * v_x * phi_dot) / (co + c["i"])
    )


def eq78_coefficients(params: CMDParams) -> dict:
    """Coefficients of eq (78) extracted numerically from the model's ``f_vy``.

    Each coefficient is read off ``f_vy`` (:func:`cmd_env.pfl.f_vy`) at states chosen so that
    one group of terms survives (no closed-form parameter formula is used):

    * ``w3`` coefficient ``a + c / (cos(theta) + i)`` at theta = 0, pi/2, 2 pi/3 -> a, c, i;
    * ``theta = pi/2`` at rest: ``-g / i`` -> g;  ``v_y = 1`` at theta = 0: ``-d / (1 + i)`` -> d;
    * ``theta_p_dot = 1`` at pi/2: ``-f / i`` -> f;
    * ``v_x = phi_dot = 1`` at theta = 0 and pi/2 -> ``k_vxphi`` (1 in eq 78) and h;
    * ``phi_dot = 1`` at pi/2 and pi/3: ``sin(theta) (-b + e / (cos + i))`` -> b, e.

    Eq (78) holds only for symmetric wheel layouts (``g~_61 = g~_62 = 0``); for other layouts
    the returned values describe the form only approximately (see the tests' residual check).
    """

    def F(th, vx=0.0, vy=0.0, dphi=0.0, dth=0.0, w3=0.0):
        p, v = _states(th, vx, vy, dphi, dth)
        return float(f_vy(p, v, np.array([0.0, 0.0, w3]), params))

    y = [F(t, w3=1.0) - F(t) for t in (0.0, math.pi / 2, 2 * math.pi / 3)]
    # y_k = a + c / (cos_k + i) with cos = 1, 0, -1/2
    r = (y[1] - y[0]) / (y[1] - y[2])
    i = 0.5 * (1 - r) / (1 + 0.5 * r)
    c = (y[1] - y[0]) / (1 / i - 1 / (1 + i))
    a = y[1] - c / i
    g = -i * F(math.pi / 2)
    d = -(1 + i) * F(0.0, vy=1.0)
    f = -i * (F(math.pi / 2, dth=1.0) - F(math.pi / 2))
    # v_x phi_dot terms: at theta = 0: -k1 + h/(1+i); at pi/2 (phi_dot^2 part removed): -k1 + h/i
    q0 = F(0.0, vx=1.0, dphi=1.0) - F(0.0, dphi=1.0)
    q1 = F(math.pi / 2, vx=1.0, dphi=1.0) - F(math.pi / 2, dphi=1.0)
    h = (q1 - q0) / (1 / i - 1 / (1 + i))
    k1 = h / i - q1
    # phi_dot^2 terms: G(theta) = sin(theta) (-b + e / (cos(theta) + i))
    G1 = F(math.pi / 2, dphi=1.0) - F(math.pi / 2)
    G2 = (F(math.pi / 3, dphi=1.0) - F(math.pi / 3)) / math.sin(math.pi / 3)
    e = (G1 - G2) / (1 / i - 1 / (0.5 + i))
    b = e / i - G1
    return dict(a=a, b=b, c=c, d=d, e=e, f=f, g=g, h=h, i=i, k_vxphi=k1)
