"""Compiled per-step work of :class:`cmd_env.envs.core.CMDCore` shared by every task (numba, loops over envs).

One step of N environments, as the fused step of :mod:`cmd_env.envs._fused` composes it:
:func:`command` (action -> wheel torques, saturation, delay, lag), the backend's step,
:func:`post_step` (time, divergence, constraints, truncation, measured state), the task's
termination, reference update and observation/error kernels, :func:`report` (observation and
the reported error, torques and reference), the task's reward. Each loops over the envs with
scalar arithmetic, so env ``i`` of a batch does exactly what a single env does (the same
operations in the same order: bit for bit, ``tests/envs/test_vector.py``), and there are no
numpy temporaries per step (``benchmarks/bench_envs.py``).

The kernels read the core's named state (:mod:`cmd_env.envs._layout`): ``s`` the settings
(scalars), ``w`` the per-core arrays and per-env state, ``rec`` the columns of this step's
records (the ``info`` entries).

Without numba the same functions run interpreted (:func:`cmd_env.model._fast.jit`): correct and
slow.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.envs import rng
from cmd_env.model._fast import jit


@jit(inline=True)
def clip_rows(a, ac, clipped):
    """``ac = min(max(a, -1), 1)``, ``clipped[j]``: row ``j`` changed; the flat index of the
    first non-finite entry of ``a`` (nothing is written then) or -1."""
    N, m = a.shape
    for j in range(N):
        for i in range(m):
            if not math.isfinite(a[j, i]):
                return j * m + i
    for j in range(N):
        c = False
        for i in range(m):
            x = a[j, i]
            y = min(max(x, -1.0), 1.0)
            c = c or y != x
            ac[j, i] = y
        clipped[j] = c
    return -1


@jit(inline=True)  # (inlined into each task's fused step: no call boundary, so numba prunes the refcounts of the named state)
def command(x, s, w, rec):
    """Wheel torques from the action (or, ``s.clip`` False, from body inputs ``u``: the w mode).

    ``s.direct``: ``tau = a tau_max`` (torque mode, no saturation possible); else ``u = x
    scale``, ``tau = Lambda^+ u`` (summed left to right), non-finite rows zeroed
    (``rec.tau_bad``), clipped to ``+-tau_max`` per wheel (``rec.tau_saturated``). Then the
    delay line (``s.delay`` periods) and the first-order lag (``s.lag`` = 1 - exp(-dt/T), 1 for
    none) update ``w.tau_act`` in place. ``rec.tau_demanded`` gets the demanded torques, the
    ``tau`` constraint value their max |.|. Returns the flat index of a non-finite action entry
    (nothing changed then) or -1."""
    N, m = x.shape
    nw = s.nw
    lam_pinv, delay_buf, tau_act = w.lam_pinv, w.delay_buf, w.tau_act
    per_env = lam_pinv.shape[0] > 1
    delay = s.delay
    tau_max = s.tau_max
    sat_thr = s.sat_thr
    lag = s.lag
    scratch = np.empty(N * m + nw + m)  # one allocation: clipped actions, torques, body inputs
    ac = scratch[:N * m].reshape((N, m))
    if s.clip:
        bad = clip_rows(x, ac, rec.action_clipped)
        if bad >= 0:
            return bad
    else:
        for j in range(N):
            for c in range(m):
                ac[j, c] = x[j, c]
    tau = scratch[N * m:N * m + nw]
    u = scratch[N * m + nw:]
    for j in range(N):
        if s.direct:
            for i in range(nw):
                tau[i] = ac[j, i] * tau_max
        else:
            r = j if per_env else 0
            for c in range(m):
                u[c] = ac[j, c] * w.scale[c]
            ok = True
            for i in range(nw):
                acc = lam_pinv[r, i, 0] * u[0]
                for c in range(1, m):
                    acc = acc + lam_pinv[r, i, c] * u[c]
                tau[i] = acc
                ok = ok and math.isfinite(acc)
            if not ok:
                for i in range(nw):
                    tau[i] = 0.0
            rec.tau_bad[j] = not ok
        dem = 0.0
        sat = False
        for i in range(nw):
            t = tau[i]
            rec.tau_demanded[j, i] = t
            a = abs(t)
            dem = max(dem, a)
            sat = sat or a > sat_thr
            tau[i] = min(max(t, -tau_max), tau_max)
        rec.constraint_values[j, 3] = dem
        rec.tau_saturated[j] = sat
        for i in range(nw):
            if delay > 0:
                applied = delay_buf[j, 0, i]
                for d in range(delay - 1):
                    delay_buf[j, d, i] = delay_buf[j, d + 1, i]
                delay_buf[j, delay - 1, i] = tau[i]
            else:
                applied = tau[i]
            if lag < 1.0:
                tau_act[j, i] = tau_act[j, i] + lag * (applied - tau_act[j, i])
            else:
                tau_act[j, i] = applied
    return -1


@jit(inline=True)  # (inlined into each task's fused step: no call boundary, so numba prunes the refcounts of the named state)
def post_step(s, w, rec, p0, v0, p, v, D, E):
    """After the backend step: time, divergence, finite stand-in state, constraints, truncation.

    ``w.steps`` advance in place and ``t = steps dt`` (no accumulated round-off: the same times
    on any grid). ``D`` (N, 4) is the backend's state derivative ``v_dot`` at the end of the
    step, ``E`` (N, 2) the MuJoCo-only constraint values (|roll|, smallest wheel normal
    force), read when ``s.ncon`` = 6. Diverged envs (non-finite or beyond ``w.v_lim``, or a
    non-finite demanded torque) take their pre-step state as stand-in (non-finite entries 0).
    ``w.S[0]``, ``w.S[1]`` get the (stand-in) true ``p``, ``v``; ``w.S[2]``, ``w.S[3]`` the
    measured ones (``+ w.offset``, the (N, 8) bias + noise in sensor order, when
    ``s.measured``). ``s.max_steps < 0``: no time limit. Constraint ``c`` is violated when its
    value is not ``<= viol_thr[c]`` (NaN included), the last (lift-off) when it is not ``>
    bounds[5]``; ``rec.cpen`` is the mean over the ``s.ncon`` active constraints of
    ``clip(|c|/c_bar - 1, 0, 1)`` (lift-off: 1 when violated). Termination is the task's
    (:mod:`cmd_env.envs._fused` runs its kernel next)."""
    N = p.shape[0]
    dt = s.dt
    forced = s.forced
    max_steps = s.max_steps
    ncon = s.ncon
    ps = w.S[0]
    vs = w.S[1]
    steps, t = w.steps, w.t
    cv = rec.constraint_values
    for j in range(N):
        steps[j] += 1
        t[j] = steps[j] * dt
        ok = not rec.tau_bad[j]
        for i in range(4):
            ok = ok and abs(v[j, i]) <= w.v_lim[i] and math.isfinite(p[j, i])
        div = not ok
        for i in range(4):
            a = p[j, i]
            b = v[j, i]
            if div:
                a = p0[j, i] if math.isfinite(p0[j, i]) else 0.0
                b = v0[j, i] if math.isfinite(v0[j, i]) else 0.0
            ps[j, i] = a
            vs[j, i] = b
            rec.p[j, i] = a
            rec.v[j, i] = b
        rec.t[j] = t[j]
        if forced:
            c1 = D[j, 0] - vs[j, 1] * vs[j, 2]
        else:
            c1 = D[j, 0]
        cv[j, 0] = abs(ps[j, 3])
        cv[j, 1] = abs(c1)
        cv[j, 2] = abs(D[j, 2])
        if ncon > 4:
            cv[j, 4] = E[j, 0]
            cv[j, 5] = E[j, 1]
        cost = 0.0
        pen = 0.0
        for c in range(ncon):
            x = cv[j, c]
            if c == 5:
                vio = not x > w.bounds[5]
                e = 1.0 if vio else 0.0
            else:
                vio = not x <= w.viol_thr[c]
                e = x / w.bounds[c] - 1.0
                if e != e or e > 1.0:  # NaN counts as the largest excess
                    e = 1.0
                elif e < 0.0:
                    e = 0.0
            rec.violations[j, c] = vio
            cost += 1.0 if vio else 0.0
            pen += e
        rec.cost[j] = cost
        rec.cpen[j] = pen / ncon
        rec.tipped[j] = w.tipped[j] != 0
        rec.diverged[j] = div
        rec.truncated[j] = max_steps >= 0 and steps[j] >= max_steps
        _measure(w.S, s.measured, w.offset, j)


@jit(inline=True)
def _measure(S, measured, offset, j):
    """Measured state ``S[2, j]``, ``S[3, j]`` of env ``j`` from the true ``S[0, j]``, ``S[1, j]``;
    the sensor order of ``offset`` is (theta_p, theta_p_dot, v_x, v_y, phi_dot, x, y, phi)."""
    if measured:
        S[2, j, 0] = S[0, j, 0] + offset[j, 5]
        S[2, j, 1] = S[0, j, 1] + offset[j, 6]
        S[2, j, 2] = S[0, j, 2] + offset[j, 7]
        S[2, j, 3] = S[0, j, 3] + offset[j, 0]
        S[3, j, 0] = S[1, j, 0] + offset[j, 2]
        S[3, j, 1] = S[1, j, 1] + offset[j, 3]
        S[3, j, 2] = S[1, j, 2] + offset[j, 4]
        S[3, j, 3] = S[1, j, 3] + offset[j, 1]
    else:
        for i in range(4):
            S[2, j, i] = S[0, j, i]
            S[3, j, i] = S[1, j, i]


@jit
def measure(S, measured, offset):
    """:func:`_measure` for every row (the reset path)."""
    for j in range(S.shape[1]):
        _measure(S, measured, offset, j)


@jit(inline=True)
def observe(S, tobs, privileged, low, high, obs):
    """Observation rows (float32, clipped to ``[low, high]``, NaN -> 0) from the measured state,
    the task part ``tobs`` and, ``privileged``, the true state."""
    N = S.shape[1]
    k = tobs.shape[1]
    D = obs.shape[1]
    row = np.empty(D)
    for j in range(N):
        row[0] = S[2, j, 3]
        row[1] = S[3, j, 3]
        row[2] = S[3, j, 0]
        row[3] = S[3, j, 1]
        row[4] = S[3, j, 2]
        for i in range(k):
            row[5 + i] = tobs[j, i]
        if privileged:
            o = 5 + k
            row[o] = S[0, j, 0]
            row[o + 1] = S[0, j, 1]
            row[o + 2] = math.sin(S[0, j, 2])
            row[o + 3] = math.cos(S[0, j, 2])
            row[o + 4] = S[0, j, 3]
            for i in range(4):
                row[o + 5 + i] = S[1, j, i]
        for i in range(D):
            x = np.float32(row[i])  # clip after the cast: the bounds are float32 numbers
            if x < low[i]:
                x = np.float32(low[i])
            elif x > high[i]:
                x = np.float32(high[i])
            obs[j, i] = x if x == x else np.float32(0.0)


@jit(inline=True)  # (inlined into each task's fused step: no call boundary, so numba prunes the refcounts of the named state)
def report(s, w, rec, R, obs):
    """The observation (:func:`observe`; diverged envs keep their last one, ``w.last_obs`` is
    updated) and the reported tracking error (non-finite -> 0), applied torques and the task's
    reference columns ``w.rcols`` of ``R``."""
    observe(w.S, w.tobs, s.privileged, w.low, w.high, obs)
    N, ne = w.err.shape
    for j in range(N):
        for q in range(w.rcols.shape[0]):
            rec.reference[j, q] = R[j, w.rcols[q]]
    for j in range(N):
        for i in range(ne):
            e = w.err[j, i]
            rec.tracking_error[j, i] = e if math.isfinite(e) else 0.0
        for i in range(s.nw):
            rec.tau[j, i] = w.tau_act[j, i]
        for i in range(obs.shape[1]):
            if rec.diverged[j]:
                obs[j, i] = np.float32(w.last_obs[j, i])  # (float32 values, stored exactly)
            w.last_obs[j, i] = obs[j, i]


@jit
def reset_rows(idx, t, steps, tau_act, delay_buf):
    """Zero the time, step count, actuator state and delay line of envs ``idx``."""
    for j in idx:
        t[j] = 0.0
        steps[j] = 0
        for i in range(tau_act.shape[1]):
            tau_act[j, i] = 0.0
            for d in range(delay_buf.shape[1]):
                delay_buf[j, d, i] = 0.0


@jit
def initial_state(keys, init_theta_p, init_velocity, P, V):
    """Initial states from the episode keys (draw 0 of the reset stream, 5 numbers ``u``):
    ``theta_p = (2 u_0 - 1) init_theta_p``, ``(v_x, v_y, phi_dot, theta_p_dot) =
    (2 u_{1..4} - 1) init_velocity``, position and heading 0."""
    for q in range(keys.shape[0]):
        for i in range(4):
            P[q, i] = 0.0
        P[q, 3] = (2 * rng.uniform1(keys[q], rng.STREAM_RESET, 0, 5, 0) - 1) * init_theta_p
        for i in range(4):
            V[q, i] = (2 * rng.uniform1(keys[q], rng.STREAM_RESET, 0, 5, 1 + i) - 1) * init_velocity


@jit(inline=True)
def segment_update(R, sel, t):
    """Piecewise-constant references on the rows ``R`` = [ref (3), next start (1), starts (K),
    values (K x 3)]: ``ref[j] = values[j, seg]`` with ``seg`` the last segment whose start
    (increasing) is ``<= t[j] + 1e-9``; the next start is inf after the last.
    ``sel`` (indices) re-evaluates those envs; empty ``sel``: every env whose next start is
    reached (times only grow between resets, so that is the same segment)."""
    K = (R.shape[1] - 4) // 4
    all_envs = sel.shape[0] == 0
    n = t.shape[0] if all_envs else sel.shape[0]
    for q in range(n):
        j = q if all_envs else sel[q]
        tj = t[j] + 1e-9
        if all_envs and not R[j, 3] <= tj:
            continue
        seg = -1
        for c in range(K):
            if R[j, 4 + c] <= tj:
                seg += 1
        # (seg = -1, before the first start, never happens -- starts[0] = 0 and t >= 0 -- and
        # would read the last value with the first start next, as numpy's index -1 did)
        last = seg if seg >= 0 else K - 1
        for i in range(3):
            R[j, i] = R[j, 4 + K + 3 * last + i]
        R[j, 3] = R[j, 4 + seg + 1] if seg + 1 < K else np.inf


@jit(inline=True)
def no_update(R, sel, t):
    """The update kernel of a task whose reference does not change."""


@jit(inline=True)
def no_observe(R, sel, S, tobs, err):
    """The observation/error kernel of a task without task observations or tracking errors."""
