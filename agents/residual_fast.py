"""The batched compiled base of the residual env: the paper's backstepping for all N envs in one
numba call per inner step.

:class:`agents.residual.ResidualVecEnv` with ``base_factory`` keeps one base policy per env and,
on the generic path, calls each on its own observation row (Python: the observation decode,
the controller class's orchestration around its compiled laws, the policy adapter) -- about
100 us per env and inner step, which made the base the bottleneck of residual training.
:class:`CompiledBackstepping` evaluates the same step for every active env in one call of
:func:`_step_rows` from arrays:

* the decoded observation (the env's own observation, read at the indices of the base's
  :class:`cmd_env.evaluation.entries.ObservationDecoder`, as the decoder reads it);
* the controller's persistent state per env: ``theta_pr``, ``w_1``, ``w_2``, the Newton warm
  start ``theta*`` of the previous step, the stored reference and whether the env starts an
  episode (its policy's "fresh" flag);
* per-env gains (one row per env; the bases may differ in gains) and the shared model of the
  PFL (all bases must share one ``CMDParams``).

One implementation of each law: the kernel is orchestration over the compiled functions the
controller classes call -- :func:`cmd_env.pfl.scalar.u_real` (PFL feedback, eq 54/77),
:func:`cmd_env.analysis.steady_state._newton` (the warm-started theta* solve),
:func:`baselines.backstepping._law_tail` (f_ss(theta_pr), the theta_pr law (82)/(96) with (87),
the w_1 and w_2 barrier laws) -- in the order of
:meth:`baselines.backstepping._PFLController._step`. It repeats only the one-line glue of that
method: the inner pitch loop (76) ``w_3 = -K_thdp theta_p_dot - K_thp (theta_p - theta_pr)``,
the torque ``Lambda^+ u`` (:meth:`cmd_env.pfl.scalar.ScalarPFL.tau`), the normalisation
``tau / tau_max`` of :class:`baselines.policy.ControllerPolicy` and the body-velocity target
``(0, 0)`` / inertial target ``(-v_x phi_dot, -(w_1 phi_dot + v_x w_2))`` -- the same
arithmetic in the same order, so the actions are bit-identical to the per-env path (tested,
tests/agents/test_residual_fast.py).

**Deferred rows.** Whatever the compiled step does not cover is handed back, per env, to the
per-env Python path on the env's own policy object (its controller loaded with the row's
state first, read back after): a step where the warm-started Newton does not converge (theta*
saturates at its bound: the safeguarded solver, Python), a singular PFL, a barrier law too
stiff (the ConvergenceError), a non-finite observation, the reference check of an episode start
or reference change that the compiled Newton does not settle, the barrier checks of a reset, and
on InertialVelocity every episode start and reference change (its reference check sweeps 32
headings; Python). The kernel leaves a deferred row's state untouched, so the Python step runs
from exactly the state the generic path would have; its exception (InfeasibleError,
ConvergenceError, SingularityError) is the row's status, and
:class:`~agents.residual.ResidualVecEnv` ends only that env's episode, as on the generic path.

Not compiled (the generic per-env path is used): the position controller (its outer laws
(100)-(102) are Python in :mod:`baselines.backstepping`), the QP allocation (``tau_bar`` set),
LQR, MPC, any base that is not a :class:`~baselines.policy.ControllerPolicy` over a
:class:`~baselines.backstepping.BodyVelocityController` /
:class:`~baselines.backstepping.InertialVelocityController` reading the env's observation through
an ``ObservationDecoder``. The controllers' ``diagnostics`` counters (Newton iterations,
projections) count only the deferred steps on this path.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.backstepping import BodyVelocityController, InertialVelocityController, _law_tail
from cmd_env.analysis.steady_state import _newton
from cmd_env.model import _fast
from cmd_env.pfl.scalar import u_real

# columns of the per-env gain table G
_GAIN_COLUMNS = ("theta_bar_p", "K_slow", "K_r", "K_v", "K_w1", "K_w2", "K_phidot", "bar_1", "w_bar_2", "dt",
                 "K_thdp", "K_thp", "bound", "newton_xtol", "tau_max")
_NEWTON_MAX_ITER = 8  # newton_theta_ss's default (the controllers do not change it)
_CHECK_XTOL = 1e-8  # newton_theta_ss's default xtol (the body reference check uses it)
_TOL = 1e-12  # newton_theta_ss's default tol


@_fast.jit
def _step_rows(inertial, O, ix, rows, TPR, W1, W2, TS, REF, FRESH, G, k, n, Bp, Lp, thr, ftol, out, defer):
    """One control step of the backstepping law for the envs ``rows`` (module docstring).

    ``O`` (N, obs_dim) float64 observations (see :meth:`CompiledBackstepping.actions`); ``ix`` the decoder's indices of theta_p, theta_p_dot, v_x,
    v_y, phi_dot, the three reference entries and (inertial) sin_phi, cos_phi; per-env state
    ``TPR, W1, W2, TS`` (theta_pr, w_1, w_2, theta*), ``REF`` (N, 3) the stored reference,
    ``FRESH`` the envs whose next step starts an episode; ``G`` (N, len(_GAIN_COLUMNS)) gains;
    ``k, n, Bp, thr`` the PFL model, ``Lp`` Lambda^+ (n_w, 3), ``ftol`` Newton's residual
    tolerance. Writes ``out[i]`` (the normalised action) and commits the state of every row it
    completes; sets ``defer[i]`` (state untouched) where the Python path must take the step."""
    zero = 0.0
    for q in range(rows.shape[0]):
        i = rows[q]
        th = float(O[i, ix[0]])
        dth = float(O[i, ix[1]])
        vx = float(O[i, ix[2]])
        vy = float(O[i, ix[3]])
        dphi = float(O[i, ix[4]])
        r0 = float(O[i, ix[5]])
        r1 = float(O[i, ix[6]])
        r2 = float(O[i, ix[7]])
        phi = zero
        if inertial:
            phi = math.atan2(float(O[i, ix[8]]), float(O[i, ix[9]]))
        # _state8 / _ref3: a non-finite state or reference raises there (StateShapeError)
        s = zero + zero + zero + phi + th + vx + vy + dphi + dth
        if not (math.isfinite(s) and math.isfinite(r0) and math.isfinite(r1) and math.isfinite(r2)):
            defer[i] = True
            continue
        g = G[i]
        theta_bar_p, bound = g[0], g[12]
        changed = FRESH[i] or r0 != REF[i, 0] or r1 != REF[i, 1] or r2 != REF[i, 2]
        if changed:
            if inertial:  # (the 32-heading reference check and the reset of w_1: Python)
                defer[i] = True
                continue
            # BodyVelocityController._check_reference: newton_theta_ss(0, ref, bound, theta0=0)
            c_th, c_dF, c_it, c_st = _newton(0.0, complex(r0, 0.0), complex(r1, 0.0), complex(r2, 0.0), bound, 0.0, ftol,
                                  _NEWTON_MAX_ITER, _CHECK_XTOL, k, n, thr)
            if c_st != 0:
                defer[i] = True
                continue
        if FRESH[i]:
            # reset(state): theta_pr = theta_p, w_1 = w_2 = 0, theta* = 0; the barrier checks
            if not (abs(th) < theta_bar_p and 0.0 < g[7] and 0.0 < g[8]):
                defer[i] = True
                continue
            th_r, w1, w2, ts = th, 0.0, 0.0, 0.0
        else:
            th_r, w1, w2, ts = TPR[i], W1[i], W2[i], TS[i]
        # _PFLController._step
        if inertial:
            c, sn = np.cos(phi), np.sin(phi)
            vxr, vyr, dphir = c * r0 + sn * r1, -sn * r0 + c * r1, r2
        else:
            vxr, vyr, dphir = r0, r1, r2
        w3 = -g[10] * dth - g[11] * (th - th_r)  # (76)
        u0, u1, u2, a, ok = u_real(th, vx, vy, dphi, dth, w1, w2, w3, k, n, Bp, thr)
        if not ok:
            defer[i] = True
            continue
        if inertial:
            target, target_rate = -vx * dphi, -(w1 * dphi + vx * w2)
        else:
            target, target_rate = 0.0, 0.0
        th0 = ts
        if not -bound <= th0 <= bound:
            th0 = 0.0
        th_s, dF, n_it, st = _newton(target, complex(vx, 0.0), complex(vy, 0.0), complex(dphi, 0.0), bound, th0, ftol,
                                  _NEWTON_MAX_ITER, g[13], k, n, thr)
        if st != 0:
            defer[i] = True
            continue
        th_n, w1_n, w2_n, ks, proj, st2, L = _law_tail(inertial, th, th_r, vx, vy, dphi, w1, a, w2, vxr, vyr, dphir,
                                                  target_rate, th_s, dF, target, False, theta_bar_p, g[1], g[2],
                                                  g[3], g[4], g[5], g[6], g[7], g[8], g[9], k, n, thr)
        if st2 != 0:
            defer[i] = True
            continue
        TPR[i], W1[i], W2[i], TS[i] = th_n, w1_n, w2_n, th_s
        REF[i, 0], REF[i, 1], REF[i, 2] = r0, r1, r2
        FRESH[i] = False
        tau_max = g[14]
        for j in range(Lp.shape[0]):
            out[i, j] = (Lp[j, 0] * u0 + Lp[j, 1] * u1 + Lp[j, 2] * u2) / tau_max


class CompiledBackstepping:
    """The per-env backstepping bases of a residual env, stepped in one compiled call
    (module docstring). Build with :meth:`from_policies` (None when the bases cannot be
    compiled); :meth:`actions` has the contract of the generic path of
    :meth:`agents.residual.ResidualVecEnv.base_actions`."""

    def __init__(self, policies, inertial: bool, ix, G, sp, Lp):
        self.policies = list(policies)
        self.inertial = bool(inertial)
        self.ix = np.asarray(ix, dtype=np.int64)
        self.G = np.ascontiguousarray(G, dtype=np.float64)
        self.sp = sp
        self.Lp = np.ascontiguousarray(Lp, dtype=np.float64)
        self.ftol = _TOL * max(1.0, sp.params.g)
        n = len(self.policies)
        self.TPR, self.W1, self.W2, self.TS = (np.zeros(n) for _ in range(4))
        self.REF = np.zeros((n, 3))
        self.FRESH = np.ones(n, dtype=bool)
        self.m = self.Lp.shape[0]
        self.n_deferred = 0  # steps taken by the Python path (deferred rows)

    @classmethod
    def from_policies(cls, policies):
        """A :class:`CompiledBackstepping` over ``policies`` (one per env), or None when any of
        them is not a compilable backstepping base (module docstring)."""
        from baselines.policy import ControllerPolicy
        from cmd_env.evaluation.entries import SENSORS, ObservationDecoder

        policies = list(policies)
        if not policies:
            return None
        rows, kinds, sp, ix = [], set(), None, None
        for p in policies:
            if type(p) is not ControllerPolicy or type(p.obs_layout) is not ObservationDecoder:
                return None
            ctrl = p.controller
            if type(ctrl) not in (BodyVelocityController, InertialVelocityController):
                return None
            if len(p._copies) != 1 or ctrl.gains.tau_bar is not None:
                return None
            dec = p.obs_layout
            inertial = type(ctrl) is InertialVelocityController
            names = (["x_dot_ref", "y_dot_ref", "phi_dot_ref", "sin_phi", "cos_phi"] if inertial else
                     ["v_x_ref", "v_y_ref", "phi_dot_ref"])
            if dec.task != ("InertialVelocity" if inertial else "BodyVelocity"):
                return None
            this_ix = [dec.ix[s] for s in SENSORS] + [dec.ix[s] for s in names]
            if sp is None:
                sp, ix = ctrl.sp, this_ix
            elif ctrl.sp.params != sp.params or this_ix != ix:
                return None
            kinds.add(inertial)
            g = ctrl.gains
            scale = p.tau_max if p.action == "normalized" else 1.0
            rows.append([g.theta_bar_p, g.K_slow, g.K_r, g.K_v, g.K_w1, g.K_w2, g.K_phidot,
                         g.v_bar_xf if inertial else g.w_bar_1, g.w_bar_2, ctrl.dt, g.K_thdp, g.K_thp,
                         g.theta_ss_frac * g.theta_bar_p, ctrl.newton_xtol, scale])
        if len(kinds) != 1:
            return None
        return cls(policies, kinds.pop(), ix, np.array(rows), sp, sp._Lp)

    def reset(self) -> None:
        """Every env starts an episode at its next step (the policies' ``reset()``)."""
        self.FRESH[:] = True
        for p in self.policies:
            p.reset()

    def actions(self, obs, start, rows=None):
        """``(a_base (N, m), errors)`` for the envs ``rows`` (default all): one compiled call,
        then the deferred rows on their own policies (Python); ``errors[i]`` the exception of
        env ``i``'s base (InfeasibleError / ConvergenceError), or None."""
        from agents.residual import BASE_ERRORS

        n = len(self.policies)
        # float64 first, as the decoder reads it: given float32 rows, LLVM narrows some of the
        # compiled model's double arithmetic (tested: u differs by 2e-9), so never pass them as is
        O = np.ascontiguousarray(obs, dtype=np.float64)
        idx = np.arange(n, dtype=np.int64) if rows is None else np.nonzero(rows)[0].astype(np.int64)
        start = np.asarray(start, dtype=bool)
        self.FRESH[idx[start[idx]]] = True
        out = np.zeros((n, self.m))
        defer = np.zeros(n, dtype=bool)
        sp = self.sp
        _step_rows(self.inertial, O, self.ix, idx, self.TPR, self.W1, self.W2, self.TS, self.REF, self.FRESH,
                   self.G, sp.k, sp.n, sp.Bp, self.Lp, sp.thr, self.ftol, out, defer)
        errors: list = [None] * n
        if defer.any():
            for i in np.nonzero(defer)[0]:
                self.n_deferred += 1
                try:
                    out[i] = self._python_step(int(i), O[i])
                except BASE_ERRORS as exc:
                    errors[i] = exc
        return out, errors

    def _python_step(self, i, row):
        """Env ``i``'s step by its own policy (the generic path) from the row's state."""
        p = self.policies[i]
        ctrl = p._copies[0]
        fresh = bool(self.FRESH[i])
        if not fresh:
            ctrl.theta_pr, ctrl.w1, ctrl.w2 = float(self.TPR[i]), float(self.W1[i]), float(self.W2[i])
            ctrl._theta_star = float(self.TS[i])
            ctrl.reference = [float(a) for a in self.REF[i]]
            ctrl._initialised = True
            if not ctrl.diagnostics:  # (reset by the compiled path: its counters start here)
                ctrl._reset_diag()
            p._fresh[0] = False
        a, _ = p.predict(row, episode_start=np.array([fresh]), deterministic=True)
        # (after an exception the env's episode ends: its next step is an episode start)
        self.TPR[i], self.W1[i], self.W2[i] = ctrl.theta_pr, ctrl.w1, ctrl.w2
        self.TS[i] = ctrl._theta_star
        self.REF[i] = ctrl.reference
        self.FRESH[i] = False
        return np.asarray(a, dtype=np.float64).reshape(self.m)
