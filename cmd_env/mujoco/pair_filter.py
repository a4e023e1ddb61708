"""Roller--floor pair filter of the compiled jointless period (``MujocoOptions.pair_filter``).

The ``rollers="jointless"`` model declares every roller--floor contact as a ``<pair>`` (96
rollers + the chassis: ``npair`` 97), and MuJoCo goes through all of them at every collision
stage: ``mj_collision`` (``engine_collision_driver.c``) runs ``filterCollisionPair`` on each
pair, whose only early-out against a plane is a bounding sphere (``mj_filterSphere``: skip if
the geom's centre is more than ``margin + gap + geom_rbound`` above the plane; an ellipsoid's
``rbound`` is its largest semi-axis), and the plane--convex narrow phase (``mjc_PlaneConvex``:
the support point; a contact iff its height ``dist <= margin``) on every pair that passes --
about 29 of the 96 on level ground, of which one or two per wheel touch. Both loops cost ~4 us
of a ~36 us physics step; with 5-6 pairs left it is ~1.5 us.

This filter compacts the model's pair list for the step's ``mj_fwdPosition``: before it,
:func:`select_pairs` computes from ``qpos`` each roller's centre height and vertical half-extent
``h = |diag(a) G^T R_w^T e_z|`` (``a`` the semi-axes, ``G`` the geom's frame in its wheel,
``R_w`` the wheel's orientation: the free joint, the optional suspension slide and the wheel
hinge, the chain that MuJoCo's kinematics evaluates) and keeps, in their order, the pairs whose
roller's lowest point is within ``margin + gap +`` :data:`SLACK` (1 um) of the floor, and every
non-roller pair (``pair_geom1/2``, ``pair_signature`` of the kept pairs moved to the front,
``npair`` set to their count through its offset in ``struct mjModel_``); right after,
:func:`restore_pairs` puts the list back. Every pair parameter other than the geoms and the
signature must be the same in all pairs (checked: the builder declares them so), so each
compacted slot carries the parameters of the pair it holds.

Why the contacts are exactly those of the unfiltered model: a dropped pair's roller has its
lowest point more than ``margin`` above the floor, so the narrow phase would have found no
contact for it; every kept pair goes through the same bounding test and narrow phase on the same
poses, and MuJoCo writes the contacts in pair order (no geom collides through contype/conaffinity
bits here: checked), so the contact array, and everything after it, is unchanged. This does not
rest on the module's kinematics: after ``mj_fwdPosition``, :func:`restore_pairs` checks from
MuJoCo's own ``geom_xpos``/``geom_xmat`` that every dropped roller clears the floor by more than
``margin +`` :data:`TOL` (1e-9 m, ~1e8 times the rounding of these ~0.03 m quantities; the floor
is the plane z = 0, so MuJoCo's plane distance is the centre's z). If one does not, the position
stage is run again on the full list (counted in ``stats[S_REDO]``; the stage is a function of
``qpos`` and the model, so the rerun gives the unfiltered result). The kinematics only decides
how much is filtered (centre heights and half-heights agree with MuJoCo's poses to ~1e-16 m;
no redo in any test run).

Used (``tables[0][0] == 1``) only where the argument holds, else the plain ``mj_fwdPosition``
runs: ``rollers="jointless"`` with ellipsoid rollers, ``contact_pairs=True`` (every pair with
the floor), the floor a world plane through the origin with normal +z, the wheels unrotated
children of the free pendulum with (slide,) hinge joints (hinge at the wheel origin), no margin
override or sleep, and ``npair``'s offset found and checked on a probe
model. Outside the compiled call the model is never left compacted (``mj_forward``, rendering,
``to_xml`` see all pairs).
"""

from __future__ import annotations

import mujoco
import numpy as np

from cmd_env.model._fast import jit

#: a roller whose lowest point is predicted within ``margin + gap`` plus this [m] of the floor
#: keeps its pair
SLACK = 1e-6
#: a dropped roller must clear the floor by ``margin`` plus this [m], else the step is redone
TOL = 1e-9

# stats: steps filtered, steps redone (a dropped roller was within reach), pairs tested
S_STEPS, S_REDO, S_TESTED = 0, 1, 2

#: the pair fields that must be equal in every pair (the compacted list keeps each slot's own)
PAIR_PARAMS = ("pair_dim", "pair_friction", "pair_solref", "pair_solreffriction", "pair_solimp",
               "pair_margin", "pair_gap", "pair_adhesion")


def _npair_offset():
    """Offset of ``npair`` in ``struct mjModel_`` (from ``mujoco.introspect``, checked on a probe
    model with a known count), or ``None``."""
    import ctypes

    try:
        from mujoco.introspect import structs

        from cmd_env.mujoco._fast import _struct

        off = _struct("mjModel", structs.STRUCTS, stop="nexclude")
        o_p, o_e = off.npair.offset, off.nexclude.offset
        m = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom name='a' type='plane' size='1 1 .1'/><body><freejoint/>"
            "<geom name='b' size='.1'/><geom name='c' size='.1'/></body></worldbody><contact>"
            "<pair geom1='a' geom2='b'/><pair geom1='a' geom2='c'/><pair geom1='b' geom2='c'/>"
            "<exclude body1='world' body2='world'/></contact></mujoco>")
        a = m._address
        if (ctypes.c_int.from_address(a + o_p).value, ctypes.c_int.from_address(a + o_e).value) != (3, 1):
            return None
        return o_p
    except Exception:  # noqa: BLE001 - no layout: no filter
        return None


def _why_not(model, index, options) -> str | None:
    m = model
    J = mujoco.mjtJoint
    if options.rollers != "jointless":
        return "rollers are not 'jointless'"
    if not options.contact_pairs or m.npair == 0:
        return "contact_pairs=False"
    if m.opt.enableflags & (int(mujoco.mjtEnableBit.mjENBL_OVERRIDE) | int(mujoco.mjtEnableBit.mjENBL_SLEEP)):
        return "margin override or sleep enabled"
    f = index.floor_geom
    if (m.geom_type[f] != mujoco.mjtGeom.mjGEOM_PLANE or m.geom_bodyid[f] != 0 or np.any(m.geom_pos[f] != 0)
            or np.any(m.geom_quat[f] != [1, 0, 0, 0]) or np.any(m.body_pos[0] != 0)
            or np.any(m.body_quat[0] != [1, 0, 0, 0])):
        return "the floor is not the world plane z = 0"
    geoms = index.roller_geoms.ravel()
    if np.any(m.geom_type[geoms] != mujoco.mjtGeom.mjGEOM_ELLIPSOID):
        return "the rollers are not ellipsoids"
    if np.any(m.geom_contype != 0) or np.any(m.geom_conaffinity != 0):
        return "some geom collides through contype/conaffinity as well"
    for name in PAIR_PARAMS:
        a = np.asarray(getattr(m, name))
        if np.any(a != a[:1]):
            return f"the pairs differ in {name}"
    pend = index.pendulum_body
    root = m.body_jntadr[pend]
    if m.body_jntnum[pend] != 1 or m.jnt_type[root] != J.mjJNT_FREE or m.body_parentid[pend] != 0:
        return "the pendulum is not a free body"
    for w, b in enumerate(index.wheel_bodies):
        if m.body_parentid[b] != pend or np.any(m.geom_bodyid[index.roller_geoms[w]] != b):
            return "a roller is not fixed to its wheel, or a wheel not a child of the pendulum"
        if not np.array_equal(m.body_quat[b], [1.0, 0.0, 0.0, 0.0]):
            return "a wheel body is rotated in the pendulum"
        types = [int(m.jnt_type[j]) for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])]
        if types not in ([J.mjJNT_HINGE], [J.mjJNT_SLIDE, J.mjJNT_HINGE]):
            return "a wheel's joints are not (slide,) hinge"
        if np.any(m.jnt_pos[m.body_jntadr[b] + len(types) - 1] != 0):
            return "a wheel hinge is not anchored at the wheel origin"
    rollers = {int(g) for g in geoms}
    seen = []
    for k in range(m.npair):
        g1, g2 = int(m.pair_geom1[k]), int(m.pair_geom2[k])
        if g1 != f and g2 != f:
            return "a pair does not involve the floor"
        g = g2 if g1 == f else g1
        if g in rollers:
            seen.append(g)
    if sorted(seen) != sorted(rollers):
        return "a roller has no single floor pair"
    if _npair_offset() is None:
        return "mjModel.npair's offset is unknown"
    return None


def build_tables(model, data, index, options, enabled: bool = True):
    """``(tables, why_not)``: the filter's arguments for ``_fast.fwd_position`` (views of
    ``model``/``data``'s buffers and tables built here, see :func:`select_pairs` and
    :func:`restore_pairs`) and the reason why the filter is off (``tables[0][0] == 0``), or
    ``None`` when it is on."""
    import ctypes

    m = model
    why = None if enabled else "pair_filter=False"
    if why is None:
        why = _why_not(m, index, options)
    nw, nr = index.roller_geoms.shape
    geoms = index.roller_geoms.ravel()
    n = geoms.size
    npair = int(m.npair)
    wheel_i = np.full((nw, 2), -1, np.int64)
    wheel_f = np.zeros((nw, 11))
    roller_g = np.zeros(n, np.int64)
    rc = np.zeros((16, n))  # per roller (columns): geom pos (3), G diag(a) row-major (9), a (3), max a
    pair_roller = np.full(npair, -1, np.int64)
    thr = np.zeros(2)
    npair_ref = np.zeros(1, np.int32)  # (a placeholder when off)
    if why is None:
        npair_ref = np.ctypeslib.as_array((ctypes.c_int32 * 1).from_address(m._address + _npair_offset()))
        for w, b in enumerate(index.wheel_bodies):
            j0, nj = m.body_jntadr[b], m.body_jntnum[b]
            h = j0 + nj - 1  # the hinge (after the slide, if any)
            wheel_f[w, 0:3] = m.body_pos[b]
            if nj == 2:
                wheel_i[w, 0] = m.jnt_qposadr[j0]
                wheel_f[w, 3:6] = m.jnt_axis[j0]
                wheel_f[w, 6] = m.qpos0[m.jnt_qposadr[j0]]
            wheel_i[w, 1] = m.jnt_qposadr[h]
            wheel_f[w, 7:10] = m.jnt_axis[h]
            wheel_f[w, 10] = m.qpos0[m.jnt_qposadr[h]]
        for k, g in enumerate(geoms):
            roller_g[k] = g
            G = np.zeros(9)
            mujoco.mju_quat2Mat(G, m.geom_quat[g])  # (the geom's frame in its wheel)
            G = G.reshape(3, 3)
            rc[0:3, k] = m.geom_pos[g]
            rc[3:12, k] = (G * m.geom_size[g][None, :]).ravel()
            rc[12:15, k] = m.geom_size[g]
            rc[15, k] = np.max(m.geom_size[g])  # (>= the half-height in any pose)
        where = {int(g): k for k, g in enumerate(geoms)}
        for p in range(npair):
            g1, g2 = int(m.pair_geom1[p]), int(m.pair_geom2[p])
            pair_roller[p] = where.get(g2 if g1 == index.floor_geom else g1, -1)
        # keep: lowest point <= margin + gap + SLACK; a dropped one must clear margin + TOL
        thr[:] = (m.pair_margin[0] + m.pair_gap[0] + SLACK, m.pair_margin[0] + TOL)
    flag = np.array([1 if why is None else 0], np.int64)
    root = np.array([m.jnt_qposadr[m.body_jntadr[index.pendulum_body]], nr], np.int64)
    orig = np.stack([np.asarray(m.pair_geom1, np.int64), np.asarray(m.pair_geom2, np.int64),
                     np.asarray(m.pair_signature, np.int64)]) if npair else np.zeros((3, 1), np.int64)
    return (flag, data.qpos, npair_ref, m.pair_geom1, m.pair_geom2, m.pair_signature, orig, pair_roller,
            root, wheel_i, wheel_f, roller_g, rc, thr, np.zeros(4), np.zeros(n, np.bool_),
            data.geom_xpos, data.geom_xmat, np.zeros(3, np.int64)), why


@jit(inline=True)
def select_pairs(qpos, npair_ref, pg1, pg2, psig, orig, pair_roller, root, wheel_i, wheel_f,
                 rc, thr, zrow, keep):
    """Compact the model's pair list (``npair``, ``pair_geom1/2``, ``pair_signature``) to the
    pairs whose roller's lowest point at ``qpos`` is predicted within ``thr[0]`` of the floor
    (``keep[k]``, roller ``k``) and every non-roller pair, in their order. Returns the number
    kept. The pose is this module's kinematics of the chain (free joint, optional slide,
    hinge); only the filter's efficiency, not the contacts, rests on its accuracy."""
    r = root[0]
    nr = root[1]
    qw, qx, qy, qz = qpos[r + 3], qpos[r + 4], qpos[r + 5], qpos[r + 6]
    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if nq < 1e-15:
        qw, qx, qy, qz, nq = 1.0, 0.0, 0.0, 0.0, 1.0
    qw /= nq
    qx /= nq
    qy /= nq
    qz /= nq
    # the pendulum's z row and height
    z0 = 2.0 * (qx * qz - qw * qy)
    z1 = 2.0 * (qy * qz + qw * qx)
    z2 = 1.0 - 2.0 * (qx * qx + qy * qy)
    zp = qpos[r + 2]
    t0 = thr[0]
    for w in range(wheel_i.shape[0]):
        zw = zp + z0 * wheel_f[w, 0] + z1 * wheel_f[w, 1] + z2 * wheel_f[w, 2]
        s = wheel_i[w, 0]
        if s >= 0:
            zw += (z0 * wheel_f[w, 3] + z1 * wheel_f[w, 4] + z2 * wheel_f[w, 5]) * (qpos[s] - wheel_f[w, 6])
        a0, a1, a2 = wheel_f[w, 7], wheel_f[w, 8], wheel_f[w, 9]
        th = qpos[wheel_i[w, 1]] - wheel_f[w, 10]
        c = np.cos(th)
        sn = np.sin(th)
        va = (z0 * a0 + z1 * a1 + z2 * a2) * (1.0 - c)
        # z row of R Rot(a, th) = c z + s (z x a) + (1 - c)(z . a) a
        y0 = c * z0 + sn * (z1 * a2 - z2 * a1) + va * a0
        y1 = c * z1 + sn * (z2 * a0 - z0 * a2) + va * a1
        y2 = c * z2 + sn * (z0 * a1 - z1 * a0) + va * a2
        zt = zw - t0
        for k in range(w * nr, (w + 1) * nr):
            # centre height over the threshold, and the half-height h^2 (keep iff t <= h), h
            # computed only when the bounding sphere reaches (most rollers are well clear)
            t = zt + y0 * rc[0, k] + y1 * rc[1, k] + y2 * rc[2, k]
            if t <= 0.0:
                keep[k] = True
            elif t <= rc[15, k]:
                e0 = y0 * rc[3, k] + y1 * rc[6, k] + y2 * rc[9, k]
                e1 = y0 * rc[4, k] + y1 * rc[7, k] + y2 * rc[10, k]
                e2 = y0 * rc[5, k] + y1 * rc[8, k] + y2 * rc[11, k]
                keep[k] = t * t <= e0 * e0 + e1 * e1 + e2 * e2
            else:  # (and NaN)
                keep[k] = False
    j = 0
    for p in range(pair_roller.shape[0]):
        k = pair_roller[p]
        if k < 0 or keep[k]:
            if j != p:
                pg1[j] = orig[0, p]
                pg2[j] = orig[1, p]
                psig[j] = orig[2, p]
            j += 1
    npair_ref[0] = j
    return j


@jit(inline=True)
def restore_pairs(npair_ref, pg1, pg2, psig, orig, roller_g, rc, thr, keep, geom_xpos, geom_xmat, stats):
    """After ``mj_fwdPosition`` on the compacted list: put the model's pair list back and return
    whether every dropped roller clears the floor by more than ``thr[1]`` (margin + TOL), from
    MuJoCo's own geom poses (``False``: redo the position stage with the full list)."""
    j = npair_ref[0]
    for p in range(j):
        pg1[p] = orig[0, p]
        pg2[p] = orig[1, p]
        psig[p] = orig[2, p]
    npair_ref[0] = orig.shape[1]
    clear = thr[1]
    bad = False
    for k in range(roller_g.shape[0]):
        if keep[k]:
            continue
        g = roller_g[k]
        t = geom_xpos[g, 2] - clear  # (the floor is z = 0: MuJoCo's plane distance is z)
        if t <= 0.0:
            bad = True
        elif t <= rc[15, k]:  # (within the bounding sphere: the half-height along z)
            a0 = rc[12, k] * geom_xmat[g, 6]
            a1 = rc[13, k] * geom_xmat[g, 7]
            a2 = rc[14, k] * geom_xmat[g, 8]
            bad |= t * t <= a0 * a0 + a1 * a1 + a2 * a2
    stats[S_STEPS] += 1
    stats[S_TESTED] += j
    if bad:
        stats[S_REDO] += 1
    return not bad
