"""Compiled per-physics-step work of :class:`~cmd_env.mujoco.sim.MujocoCMD` (numba).

Before every ``mj_step`` the roller model needs two things MuJoCo has no element for
(:meth:`MujocoCMD.pre_step`): the rolling-friction ground torque on each wheel and the
massless-roller emulation (free rollers spun at eq (7)'s rate, ``k_vr`` hinge damping at the
contact radius on the rollers in contact). :func:`pre_step` does both in one compiled call on
views of the ``MjModel``/``MjData`` buffers, with the same floating-point operations in the same
order as the numpy version it replaced (bit-identical trajectories, tested against a numpy
re-implementation in ``tests/mujoco/test_fast.py``). It releases the GIL (``nogil``), so the
batched backend's threads overlap it as they overlap ``mj_step``.

Contacts: the per-contact fields are read through strided views of MuJoCo's ``mjContact`` array
(:func:`contact_views`), which MuJoCo keeps at the start of ``mjData``'s arena (its address is
checked by the caller at every control period and the views rebuilt if it moved). Without
numba (``CMD_BENCH_NO_NUMBA=1``) the same functions run interpreted.
"""

from __future__ import annotations

import ctypes

import numpy as np

from cmd_env.model._fast import jit

#: bit flags of :func:`pre_step`'s ``flags`` argument
ROLLING_FRICTION, MASSLESS = 1, 2

# layout of the integer / float tables handed to pre_step (built once per model)
I_ROOT, I_PEND, I_FLAGS = 0, 1, 2
F_KVR, F_KRW = 0, 1


def contact_views(data):
    """``(address, geom (n, 2) int32, pos (n, 3) float64)``: views of ``data``'s contact
    array, as many entries as its arena can hold, or ``None`` while it has no contact.

    Built from the field addresses of ``data.contact`` (strides = ``sizeof(mjContact)``); the
    views stay valid as long as ``data`` lives and MuJoCo keeps its contacts at this address
    (the caller compares ``address`` with :func:`contact_address` and rebuilds on a change).
    """
    c = data.contact
    if len(c.dist) == 0:
        return None
    base = c.dist.__array_interface__["data"][0]
    stride = c.geom.strides[0]
    g_off = c.geom.__array_interface__["data"][0] - base
    p_off = c.pos.__array_interface__["data"][0] - base
    n_max = max(1, int(data.narena) // stride)
    nbytes = stride * n_max
    buf = np.ctypeslib.as_array((ctypes.c_uint8 * nbytes).from_address(base))
    geom = np.lib.stride_tricks.as_strided(buf[g_off:].view(np.int32), (n_max, 2), (stride, 4))
    pos = np.lib.stride_tricks.as_strided(buf[p_off:].view(np.float64), (n_max, 3), (stride, 8))
    return base, geom, pos


def contact_address(data) -> int:
    """Address of ``data``'s first contact (meaningful only while ``data.ncon > 0``)."""
    return data.contact.dist.__array_interface__["data"][0]


@jit
def pre_step(ncon, cgeom, cpos, xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body,
             roller_dofs, spin_per_vx, inv_b2, wheel_dof, wheel_body, ints, floats, free, damp):
    """One ``MujocoCMD.pre_step`` on the buffers of a model and its data (in place).

    ``ints`` = (root dof, pendulum body, flags), ``floats`` = (k_vr, k_rw); ``free``/``damp``
    are scratch arrays (one entry per roller). Rolling friction (flag ``ROLLING_FRICTION``):
    ``xfrc[wheel, 3:6] = -k_rw (q_wheel_dot + q_pitch_dot) axle``. Massless rollers (flag
    ``MASSLESS``): every roller in a contact gets damping ``k_vr rho^2 / b^2`` (``rho``: the
    contact's distance from the roller axis), every other roller damping 0 and spin rate
    ``v_x / (b sin alpha)``.
    """
    root = ints[I_ROOT]
    pend = ints[I_PEND]
    flags = ints[I_FLAGS]
    a0 = xmat[pend, 0]  # the axle: column 0 of the pendulum's orientation
    a1 = xmat[pend, 3]
    a2 = xmat[pend, 6]
    if flags & ROLLING_FRICTION:
        k_rw = floats[F_KRW]
        for i in range(wheel_dof.shape[0]):
            tq = -k_rw * (qvel[wheel_dof[i]] + qvel[root + 3])
            b = wheel_body[i]
            xfrc[b, 3] = tq * a0
            xfrc[b, 4] = tq * a1
            xfrc[b, 5] = tq * a2
    if flags & MASSLESS:
        k_vr = floats[F_KVR]
        nr = roller_dofs.shape[0]
        for j in range(nr):
            free[j] = True
            damp[j] = 0.0
        for c in range(ncon):
            r = max(geom_roller[cgeom[c, 0]], geom_roller[cgeom[c, 1]])
            if r < 0:
                continue
            free[r] = False
            b = roller_body[r]
            r0 = cpos[c, 0] - xpos[b, 0]
            r1 = cpos[c, 1] - xpos[b, 1]
            r2 = cpos[c, 2] - xpos[b, 2]
            x0 = xmat[b, 0]  # the roller's hinge axis (its x) in world coordinates
            x1 = xmat[b, 3]
            x2 = xmat[b, 6]
            s = r0 * x0 + r1 * x1 + r2 * x2
            p0 = r0 - s * x0
            p1 = r1 - s * x1
            p2 = r2 - s * x2
            rho2 = p0 * p0 + p1 * p1 + p2 * p2
            damp[r] = k_vr * rho2 * inv_b2[r]
        v_x = a0 * qvel[root] + a1 * qvel[root + 1] + a2 * qvel[root + 2]
        for j in range(nr):
            if free[j]:
                qvel[roller_dofs[j]] = v_x * spin_per_vx[j]
            dof_damping[roller_dofs[j]] = damp[j]


def contact_records(data):
    """``(address, raw (n * stride,) uint8, stride, dist (n,) float64)``: the bytes of ``data``'s
    contact array (as many records as its arena can hold) and a view of each record's ``dist``,
    or ``None`` while it has no contact. Same validity rules as :func:`contact_views`."""
    c = data.contact
    if len(c.dist) == 0:
        return None
    base = c.dist.__array_interface__["data"][0]
    stride = c.geom.strides[0]
    n_max = max(1, int(data.narena) // stride)
    raw = np.ctypeslib.as_array((ctypes.c_uint8 * (stride * n_max)).from_address(base))
    dist = np.lib.stride_tricks.as_strided(raw.view(np.float64), (n_max,), (stride,))
    return base, raw, stride, dist


@jit
def one_contact_per_wheel(ncon, cgeom, cdist, raw, stride, geom_roller, n_rollers, best):
    """Keep one roller contact per wheel, the deepest (smallest ``dist``; the first on a tie),
    and every non-roller contact, in their order: the dropped records are squeezed out of the
    contact array in place (``raw``: its bytes). ``best``: scratch (n_w,) int64. Returns the new
    contact count (the caller sets ``data.ncon`` and rebuilds the constraints if it changed)."""
    for w in range(best.shape[0]):
        best[w] = -1
    for c in range(ncon):
        r = max(geom_roller[cgeom[c, 0]], geom_roller[cgeom[c, 1]])
        if r < 0:
            continue
        w = r // n_rollers
        if best[w] < 0 or cdist[c] < cdist[best[w]]:
            best[w] = c
    j = 0
    for c in range(ncon):
        r = max(geom_roller[cgeom[c, 0]], geom_roller[cgeom[c, 1]])
        if r >= 0 and best[r // n_rollers] != c:
            continue
        if j != c:  # records before c are already final, so the copy never reads a moved one
            for k in range(stride):
                raw[j * stride + k] = raw[c * stride + k]
        j += 1
    return j
