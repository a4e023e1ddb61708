"""Compiled per-step bookkeeping of :class:`cmd_env.envs.core.CMDCore` (numba, loops over envs).

The step of N environments is, in order: :func:`command` (action -> wheel torques,
saturation, delay, lag), the backend's step, :func:`post_step` (divergence, constraints, fall,
time limit, measured state), the task's reference update and observation/error kernels, and
:func:`finish` (observation, reward). For the built-in tasks :mod:`cmd_env.envs._fused` runs
them as one call; otherwise they are separate calls. Each loops over the envs with scalar
arithmetic, so env ``i`` of a batch does exactly what a single env does (the same operations in
the same order: bit for bit, ``tests/envs/test_vector.py``), and there are no numpy temporaries
per step (``benchmarks/bench_envs.py``).

Results go into one float64 record ``F`` (N, nf) and one bool record ``B`` (N, nb) per step,
whose columns are the ``info`` entries (:func:`float_layout`, ``B_*``); ``info`` arrays are
column views of these fresh arrays, and the single env reads its row with one ``tolist``.

Without numba the same functions run interpreted (:func:`cmd_env.model._fast.jit`): correct and
slow.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.envs import rng
from cmd_env.model._fast import jit

# ---- float record F: fixed columns, then the variable-width blocks of float_layout()
F_T = 0
F_CV = 1  # 6 constraint values (cmd_env.envs.constraints.NAMES; the last two on MuJoCo only)
NC = 6
F_COST = 7
F_TERMS = 8  # 5 reward terms: alive, tracking, effort, constraint, fall
F_REWARD = 13
F_CPEN = 14  # mean of the clipped constraint excesses (before the weight)
N_FIXED = 15

# ---- bool record B
B_VIOL = 0  # 6 violations
B_SATURATED = 6
B_CLIPPED = 7
B_FELL = 8
B_TIPPED = 9
B_DIVERGED = 10
B_TERMINATED = 11
B_TRUNCATED = 12
B_TAU_BAD = 13  # demanded torque not finite (an overflowing u or w transform): counts as divergence
NB = 14


# ---- per-core constants: float C and int I (one array each, so a kernel call passes few args)
C_DT, C_TAU_MAX, C_SAT_THR, C_LAG, C_FALL = 0, 1, 2, 3, 4
C_BOUNDS, C_VIOL, C_VLIM, C_W = 5, 11, 17, 21  # 6 bounds, 6 violation thresholds, 4 limits, 5 weights
C_H = 26  # the analytic backend's RK4 step dt / substeps
C_TS = 27  # tracking scales (one per tracking error; I_HAS_TS says whether they are used)
I_DIRECT, I_DELAY, I_MAX_STEPS, I_FORCED, I_MEASURED, I_PRIVILEGED, I_HAS_TS = range(7)
I_O_DEM, I_O_TAU, I_O_P, I_O_V, I_O_ERR, I_SUBSTEPS, I_NCON = range(7, 14)
NI = 14

# ---- workspace: the per-core persistent arrays live in one float64 buffer W and one int64
# buffer J (J[:NI] is I above), so the fused step passes two arrays instead of twenty (each
# argument of a compiled call costs ~0.1 us of numba's argument handling). Dimensions, the
# task kind and the clip flag follow I in J, then the block offsets; block_shapes() is the one
# definition of the blocks' shapes, views() hands them out (to the kernels and to Python).
I_N, I_NW, I_ND, I_NK, I_NE, I_NM, I_NO, I_NC, I_KIND, I_CLIP, I_NR, I_O_REF = range(NI, NI + 12)
W_BLOCKS = ("C", "scale", "lam_pinv", "delay_buf", "tau_act", "t", "S", "tobs", "err", "offset", "low", "high",
            "last_obs")
J_BLOCKS = ("steps", "tipped", "rcols")  # rcols: the columns of R reported in info (I_NR of them)
I_WO = NI + 12  # J[I_WO + b]: offset of W block b
I_JO = I_WO + len(W_BLOCKS)  # J[I_JO + b]: offset of J block b
NJ_HEAD = I_JO + len(J_BLOCKS)


@jit(inline=True)
def block_shapes(J):
    """Shapes of the W blocks (in ``W_BLOCKS`` order) and of the J blocks, from the dims in J."""
    n, nw, nd, nk, ne, nm, no, nc = J[I_N], J[I_NW], J[I_ND], J[I_NK], J[I_NE], J[I_NM], J[I_NO], J[I_NC]
    w = ((nc,), (3,), (nm, nw, 3), (n, nd, nw), (n, nw), (n,), (4, n, 4), (n, nk), (n, ne), (n, 8), (no,), (no,),
         (n, no))
    return w, ((n,), (n,), (J[I_NR],))


@jit(inline=True)
def _size(shape):
    s = 1
    for d in shape:
        s *= d
    return s


@jit(inline=True)
def _block(A, o, shape):
    return A[o:o + _size(shape)].reshape(shape)


@jit(inline=True)
def views(W, J):
    """The workspace blocks as arrays sharing W's and J's memory, in ``W_BLOCKS`` then
    ``J_BLOCKS`` order."""
    w, j = block_shapes(J)
    o = I_WO
    return (_block(W, J[o], w[0]), _block(W, J[o + 1], w[1]), _block(W, J[o + 2], w[2]), _block(W, J[o + 3], w[3]),
            _block(W, J[o + 4], w[4]), _block(W, J[o + 5], w[5]), _block(W, J[o + 6], w[6]),
            _block(W, J[o + 7], w[7]), _block(W, J[o + 8], w[8]), _block(W, J[o + 9], w[9]),
            _block(W, J[o + 10], w[10]), _block(W, J[o + 11], w[11]), _block(W, J[o + 12], w[12]),
            _block(J, J[I_JO], j[0]), _block(J, J[I_JO + 1], j[1]), _block(J, J[I_JO + 2], j[2]))


def make_workspace(n, nw, nd, nk, ne, nm, no, nc, nr):
    """``(W, J)`` zeroed, with the dims and block offsets filled in (see :func:`views`)."""
    J = np.zeros(NJ_HEAD, dtype=np.int64)
    J[[I_N, I_NW, I_ND, I_NK, I_NE, I_NM, I_NO, I_NC, I_NR]] = (n, nw, nd, nk, ne, nm, no, nc, nr)
    w, j = block_shapes(J)
    sizes = [int(np.prod(s)) for s in w]
    J[I_WO:I_WO + len(sizes)] = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    jsizes = [int(np.prod(s)) for s in j]
    J[I_JO:I_JO + len(jsizes)] = NJ_HEAD + np.concatenate([[0], np.cumsum(jsizes)[:-1]])
    J = np.concatenate([J, np.zeros(sum(jsizes), dtype=np.int64)])
    return np.zeros(sum(sizes)), J


def float_layout(n_w: int, n_err: int, n_ref: int = 0) -> dict:
    """Column slices of the variable-width blocks of ``F`` (and its width under ``"nf"``);
    ``"reference"``: the task's ``info_columns`` of ``R``, copied each step."""
    o = N_FIXED
    out = {}
    for name, width in (("tau_demanded", n_w), ("tau", n_w), ("p", 4), ("v", 4), ("push", 3),
                        ("tracking_error", n_err), ("reference", n_ref)):
        out[name] = (o, o + width)
        o += width
    out["nf"] = o
    return out


@jit(inline=True)
def clip_rows(a, ac, B):
    """``ac = min(max(a, -1), 1)``, ``B[:, B_CLIPPED]``; the flat index of the first non-finite
    entry of ``a`` (nothing is written then) or -1."""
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
        B[j, B_CLIPPED] = c
    return -1


@jit(inline=True)
def command(x, clip, C, I, scale, lam_pinv, delay_buf, tau_act, F, B):
    """Wheel torques from the action (or, ``clip=False``, from body inputs ``u``: the w mode).

    ``I_DIRECT``: ``tau = a tau_max`` (torque mode, no saturation possible); else ``u = x scale``,
    ``tau = Lambda^+ u`` (summed left to right), non-finite rows zeroed (``B_TAU_BAD``), clipped
    to ``+-tau_max`` per wheel (``B_SATURATED``). Then the delay line (``I_DELAY`` periods) and the
    first-order lag (``C_LAG`` = 1 - exp(-dt/T), 1 for none) update ``tau_act`` in place.
    ``F``'s ``tau_demanded`` block gets the demanded torques, ``F[:, F_CV + 3]`` their max |.|.
    Returns the flat index of a non-finite action entry (nothing changed then) or -1."""
    N, m = x.shape
    nw = tau_act.shape[1]
    per_env = lam_pinv.shape[0] > 1
    direct = I[I_DIRECT] != 0
    delay = I[I_DELAY]
    o_dem = I[I_O_DEM]
    tau_max = C[C_TAU_MAX]
    sat_thr = C[C_SAT_THR]
    lag = C[C_LAG]
    scratch = np.empty(N * m + nw + m)  # one allocation: clipped actions, torques, body inputs
    ac = scratch[:N * m].reshape((N, m))
    if clip:
        bad = clip_rows(x, ac, B)
        if bad >= 0:
            return bad
    else:
        for j in range(N):
            for c in range(m):
                ac[j, c] = x[j, c]
    tau = scratch[N * m:N * m + nw]
    u = scratch[N * m + nw:]
    for j in range(N):
        if direct:
            for i in range(nw):
                tau[i] = ac[j, i] * tau_max
        else:
            r = j if per_env else 0
            for c in range(m):
                u[c] = ac[j, c] * scale[c]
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
            B[j, B_TAU_BAD] = not ok
        dem = 0.0
        sat = False
        for i in range(nw):
            t = tau[i]
            F[j, o_dem + i] = t
            a = abs(t)
            dem = max(dem, a)
            sat = sat or a > sat_thr
            tau[i] = min(max(t, -tau_max), tau_max)
        F[j, F_CV + 3] = dem
        B[j, B_SATURATED] = sat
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


@jit(inline=True)
def post_step(p0, v0, p, v, D, E, t, steps, C, I, tipped, offset, S, F, B):
    """After the backend step: time, divergence, finite stand-in state, constraints, fall, limit.

    ``steps`` advance in place and ``t = steps dt`` (no accumulated round-off: the same times
    on any grid). ``D`` (N, 4) is the backend's state derivative ``v_dot`` at the end of the
    step, ``E`` (N, 2) the MuJoCo-only constraint values (|roll|, smallest wheel normal
    force), read when ``I_NCON`` = 6. Diverged envs (non-finite or beyond ``C_VLIM``, or a
    non-finite demanded torque) take their pre-step state as stand-in (non-finite entries 0).
    ``S[0]``, ``S[1]`` get the (stand-in) true ``p``, ``v``; ``S[2]``, ``S[3]`` the measured ones
    (``+ offset``, the (N, 8) bias + noise in sensor order, when ``I_MEASURED``).
    ``I_MAX_STEPS < 0``: no time limit. Constraint ``c`` is violated when its value is not
    ``<= C_VIOL[c]`` (NaN included), the last (lift-off) when it is not ``> C_BOUNDS[5]``; the
    penalty is the mean over the ``I_NCON`` active constraints of ``clip(|c|/c_bar - 1, 0, 1)``
    (lift-off: 1 when violated)."""
    N = p.shape[0]
    dt = C[C_DT]
    forced = I[I_FORCED] != 0
    max_steps = I[I_MAX_STEPS]
    ncon = I[I_NCON]
    o_p = I[I_O_P]
    o_v = I[I_O_V]
    ps = S[0]
    vs = S[1]
    for j in range(N):
        steps[j] += 1
        t[j] = steps[j] * dt
        ok = not B[j, B_TAU_BAD]
        for i in range(4):
            ok = ok and abs(v[j, i]) <= C[C_VLIM + i] and math.isfinite(p[j, i])
        div = not ok
        for i in range(4):
            a = p[j, i]
            b = v[j, i]
            if div:
                a = p0[j, i] if math.isfinite(p0[j, i]) else 0.0
                b = v0[j, i] if math.isfinite(v0[j, i]) else 0.0
            ps[j, i] = a
            vs[j, i] = b
            F[j, o_p + i] = a
            F[j, o_v + i] = b
        F[j, F_T] = t[j]
        c0 = abs(ps[j, 3])
        if forced:
            c1 = D[j, 0] - vs[j, 1] * vs[j, 2]
        else:
            c1 = D[j, 0]
        F[j, F_CV] = c0
        F[j, F_CV + 1] = abs(c1)
        F[j, F_CV + 2] = abs(D[j, 2])
        if ncon > 4:
            F[j, F_CV + 4] = E[j, 0]
            F[j, F_CV + 5] = E[j, 1]
        cost = 0.0
        pen = 0.0
        for c in range(ncon):
            x = F[j, F_CV + c]
            if c == 5:
                vio = not x > C[C_BOUNDS + 5]
                e = 1.0 if vio else 0.0
            else:
                vio = not x <= C[C_VIOL + c]
                e = x / C[C_BOUNDS + c] - 1.0
                if e != e or e > 1.0:  # NaN counts as the largest excess
                    e = 1.0
                elif e < 0.0:
                    e = 0.0
            B[j, B_VIOL + c] = vio
            cost += 1.0 if vio else 0.0
            pen += e
        F[j, F_COST] = cost
        F[j, F_CPEN] = pen / ncon
        tip = tipped[j] != 0
        fell = (c0 > C[C_FALL] or tip) and not div
        B[j, B_FELL] = fell
        B[j, B_TIPPED] = tip
        B[j, B_DIVERGED] = div
        B[j, B_TERMINATED] = fell or div
        B[j, B_TRUNCATED] = max_steps >= 0 and steps[j] >= max_steps
        _measure(S, I[I_MEASURED] != 0, offset, j)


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
def measure(S, I, offset):
    """:func:`_measure` for every row (the reset path)."""
    for j in range(S.shape[1]):
        _measure(S, I[I_MEASURED] != 0, offset, j)


@jit(inline=True)
def observe(S, tobs, I, low, high, obs):
    """Observation rows (float32, clipped to ``[low, high]``, NaN -> 0) from the measured state,
    the task part ``tobs`` and, ``I_PRIVILEGED``, the true state."""
    N = S.shape[1]
    k = tobs.shape[1]
    D = obs.shape[1]
    privileged = I[I_PRIVILEGED] != 0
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


@jit(inline=True)
def finish(S, tobs, err, tau_act, C, I, low, high, last_obs, obs, F, B, R, rcols):
    """The observation (:func:`observe`; diverged envs keep their last one, ``last_obs`` is
    updated), the reward and its
    terms, the reported tracking error and torques. Weights ``C_W..`` = (alive, track, effort,
    constraint, fall); ``F``'s reference block gets the columns ``rcols`` of ``R``. Reward:
    ``w_alive + w_track exp(-sum (e/s)^2) - w_effort
    mean((tau/tau_max)^2) - w_constraint sum_c clip(|c|/c_bar - 1, 0, 1) - w_fall [terminated]``."""
    observe(S, tobs, I, low, high, obs)
    o_ref = I[I_O_REF]
    for j in range(err.shape[0]):
        for q in range(rcols.shape[0]):
            F[j, o_ref + q] = R[j, rcols[q]]
    N, ne = err.shape
    nw = tau_act.shape[1]
    scaled = I[I_HAS_TS] != 0
    o_err = I[I_O_ERR]
    o_tau = I[I_O_TAU]
    tau_max = C[C_TAU_MAX]
    for j in range(N):
        s = 0.0
        for i in range(ne):
            e = err[j, i]
            F[j, o_err + i] = e if math.isfinite(e) else 0.0
            if scaled:
                e = e / C[C_TS + i]
            s += e * e
        track = math.exp(-s)
        if track != track:
            track = 0.0
        eff = 0.0
        for i in range(nw):
            a = tau_act[j, i]
            F[j, o_tau + i] = a
            a = a / tau_max
            eff += a * a
        eff = eff / nw
        t_alive = C[C_W]
        t_track = C[C_W + 1] * track
        t_eff = -C[C_W + 2] * eff
        t_con = -C[C_W + 3] * F[j, F_CPEN]
        t_fall = -C[C_W + 4] if B[j, B_TERMINATED] else 0.0
        F[j, F_TERMS] = t_alive
        F[j, F_TERMS + 1] = t_track
        F[j, F_TERMS + 2] = t_eff
        F[j, F_TERMS + 3] = t_con
        F[j, F_TERMS + 4] = t_fall
        F[j, F_REWARD] = t_alive + t_track + t_eff + t_con + t_fall
        for i in range(obs.shape[1]):
            if B[j, B_DIVERGED]:
                obs[j, i] = np.float32(last_obs[j, i])  # (float32 values, stored exactly)
            last_obs[j, i] = obs[j, i]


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
