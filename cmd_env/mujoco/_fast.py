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
import math

import numpy as np
from llvmlite import ir as _llvm_ir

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


@jit(inline=True)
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


from cmd_env.model.kinematics import inertial_to_body  # noqa: E402
from cmd_env.mujoco.bridge import (body_frame_acceleration, pendulum_angular_qvel, quat_from_yaw_pitch,  # noqa: E402
                                   yaw_pitch_roll_from_mat)

_yaw_pitch_roll = jit(yaw_pitch_roll_from_mat)  # (the bridge's functions, compiled: one definition)
_quat_from_yaw_pitch = jit(quat_from_yaw_pitch)
_pendulum_angular_qvel = jit(pendulum_angular_qvel)
_inertial_to_body = jit(inertial_to_body)
_body_frame_acceleration = jit(body_frame_acceleration)


@jit
def write_reset_state(qpos, qvel, qpos0, r, dq, wheel_qpos, wheel_dof, susp_qpos, susp_dof, theta_abs, z, p, v, xd,
                      yd, wheel_rates):
    """``bridge.state_to_qpos_qvel`` of ``(p, v)`` on data just reset (``mj_resetData``) of a
    model without roller joints, in one call: the same values bit for bit (the bridge's
    functions, compiled, and its operations in its order; tested). The caller's constants: the
    parts that depend on the data's pose alone, ``theta_abs`` the absolute wheel angles and
    ``z`` the axle height at ``qpos0``; and the parts the bridge computes with numpy:
    ``(xd, yd)`` = ``body_to_inertial`` and ``wheel_rates`` = ``inverse_kinematics``. Returns
    False, writing nothing, where ``qpos`` is not ``qpos0`` (the constants would not hold)."""
    for j in range(qpos.shape[0]):
        if qpos[j] != qpos0[j]:
            return False
    theta = p[3]
    for j in range(wheel_qpos.shape[0]):
        qpos[wheel_qpos[j]] = theta_abs[j] - theta
    qpos[r] = p[0]
    qpos[r + 1] = p[1]
    qpos[r + 2] = z
    q = _quat_from_yaw_pitch(p[2], theta)
    for j in range(4):
        qpos[r + 3 + j] = q[j]
    for j in range(susp_qpos.shape[0]):  # (the suspension at its rest deflection)
        qpos[susp_qpos[j]] = 0.0
        qvel[susp_dof[j]] = 0.0
    qvel[dq] = xd
    qvel[dq + 1] = yd
    qvel[dq + 2] = 0.0
    w0, w1, w2 = _pendulum_angular_qvel(theta, v[2], v[3])
    qvel[dq + 3] = w0
    qvel[dq + 4] = w1
    qvel[dq + 5] = w2
    for j in range(wheel_dof.shape[0]):
        qvel[wheel_dof[j]] = wheel_rates[j] - v[3]
    return True


@jit(inline=True)
def read_rows_arith(R, qvel, qacc, q_xy, w, w_axle, alpha_world, forces, i, P, V, D, E):
    """``MujocoCMD.read_rows``' arithmetic: ``qpos_qvel_to_state`` from the orientation
    ``R`` (root quaternion), ``R @ w_local`` = ``w`` and its axle component ``w_axle``;
    ``body_acceleration`` from ``alpha_world = R_xmat @ alpha``; ``|roll|`` and the smallest
    wheel normal force (NaN if any is NaN, as numpy's ``min``)."""
    phi, theta, roll = _yaw_pitch_roll(R)
    vx, vy = _inertial_to_body(phi, qvel[0], qvel[1])
    P[i, 0] = q_xy[0]
    P[i, 1] = q_xy[1]
    P[i, 2] = phi
    P[i, 3] = theta
    V[i, 0] = vx
    V[i, 1] = vy
    V[i, 2] = w[2]
    V[i, 3] = w_axle
    a0, a1, a2, a3 = _body_frame_acceleration(phi, vx, vy, w[2], qacc[0], qacc[1], alpha_world[2], qacc[3])
    D[i, 0] = a0
    D[i, 1] = a1
    D[i, 2] = a2
    D[i, 3] = a3
    f = forces[0]
    for k in range(1, forces.shape[0]):
        if f != f:
            break
        g = forces[k]
        if g != g or g < f:
            f = g
    E[i, 0] = abs(roll)
    E[i, 1] = f


# ---------------------------------------------------------------------------------------------
# The whole control period in one compiled call: MuJoCo's C API called from numba.
#
# The per-substep Python work of ``MujocoCMD.advance`` (seven binding calls and the kernel's
# dispatch per physics step, ~half of a 10 ms env step) goes away when the substep loop itself
# is compiled: numba calls MuJoCo's C functions through ctypes function pointers of the
# *same* shared library the Python bindings use (``libmujoco.so.<version>`` in the ``mujoco``
# package; ``dlopen`` of a loaded library returns the loaded one, so there is one MuJoCo in the
# process, checked by ``mj_version``), on the ``mjModel*``/``mjData*`` that the bindings'
# objects wrap (``MjModel._address``, ``MjData._address``; the caller keeps the Python objects
# alive). The functions are those the Python path calls, in the same order, on the same
# buffers, so the trajectories are bit-identical (tested). Two ``mjData`` scalars are read in
# the loop -- ``ncon`` and the ``contact`` pointer -- through one-element views at their offsets
# in ``struct mjData_``, computed from MuJoCo's own struct description (``mujoco.introspect``)
# and checked against the bindings' values on a probe model before use (:func:`c_api`); the
# same layout gives views of the warning counters (:func:`warning_numbers`), and
# ``mj_contactForce`` is called the same way for the wheel normal forces.
#
# Not available (``c_api()`` returns None, the callers keep the Python loop): without numba,
# when the library or the introspection cannot be found, or when the checks fail (a MuJoCo
# whose header differs from its introspection). Limitation: a MuJoCo *fatal* error (``mju_error``:
# e.g. its stack exhausted) inside the compiled loop cannot be turned into a Python exception
# (the bindings' error handler throws a C++ exception, which cannot cross numba's frames): it
# aborts the process; the Python loop raises ``mujoco.FatalError`` instead. The roller model
# uses ~5 % of its arena (no such error in any test or study run); warnings (e.g. a blow-up's
# ``mjWARN_BADQACC``) are counted in ``data.warning`` as before.
# ---------------------------------------------------------------------------------------------

import glob as _glob  # noqa: E402
import os as _os  # noqa: E402

from cmd_env.model._fast import AVAILABLE as _NUMBA  # noqa: E402

#: integrator codes of :func:`advance_current` (``MujocoOptions.integrator``)
INTEGRATOR_CODE = {"euler": 0, "implicit": 1, "implicitfast": 1, "rk4": 2}

_CT = {"int": ctypes.c_int, "mjtSize": ctypes.c_int64, "size_t": ctypes.c_size_t,
       "uintptr_t": ctypes.c_size_t, "mjtBool": ctypes.c_uint8, "mjtNum": ctypes.c_double,
       "float": ctypes.c_float, "mjtByte": ctypes.c_uint8}


def _ctype(t, structs):
    from mujoco.introspect import ast_nodes

    if isinstance(t, ast_nodes.PointerType):
        return ctypes.c_void_p
    if isinstance(t, ast_nodes.ArrayType):
        base = _ctype(t.inner_type, structs)
        for n in reversed(t.extents):
            base = base * n
        return base
    if t.name in _CT:
        return _CT[t.name]
    return _struct(t.name, structs)


def _struct(name, structs, stop=None):
    fields = []
    for f in structs[name].fields:
        fields.append((f.name, _ctype(f.type, structs)))
        if f.name == stop:
            break
    return type(name, (ctypes.Structure,), {"_fields_": fields})


def _load_c_api():
    """``(namespace of C functions, ncon offset, contact-pointer offset)`` or a reason string."""
    import mujoco

    if not _NUMBA:
        return "numba is not available"
    libs = sorted(_glob.glob(_os.path.join(_os.path.dirname(mujoco.__file__), "libmujoco*")))
    if not libs:
        return "no libmujoco shared library in the mujoco package"
    try:
        lib = ctypes.CDLL(libs[0])
        lib.mj_version.restype = ctypes.c_int
        if lib.mj_version() != mujoco.mj_version():
            return f"{libs[0]} is MuJoCo {lib.mj_version()}, the bindings {mujoco.mj_version()}"
        from mujoco.introspect import structs

        layout = _struct("mjData", structs.STRUCTS, stop="contact")
    except Exception as exc:  # noqa: BLE001 - any failure means: use the Python loop
        return f"MuJoCo C API unavailable: {exc!r}"
    vp, ci = ctypes.c_void_p, ctypes.c_int
    fns = {}
    for name in ("mj_checkPos", "mj_checkVel", "mj_fwdPosition", "mj_sensorPos", "mj_checkAcc",
                 "mj_Euler", "mj_implicit", "mj_forward"):
        fns[name] = getattr(lib, name)
        fns[name].argtypes = [vp, vp]
    fns["mj_forwardSkip"] = lib.mj_forwardSkip
    fns["mj_forwardSkip"].argtypes = [vp, vp, ci, ci]
    for name in ("mj_makeConstraint", "mj_island", "mj_projectConstraint", "mj_comVel"):
        fns[name] = getattr(lib, name)  # (rollers="jointless": advance_jointless)
        fns[name].argtypes = [vp, vp]
    for name in _SPLIT_PARTS:  # (the split position stage: _split_position_api)
        f = getattr(lib, name, None)
        if f is not None:
            fns[name] = f
            f.argtypes = [vp, vp, ci, ci] if name == "mj_effBuild" else [vp, vp]
    fns["mj_RungeKutta"] = lib.mj_RungeKutta
    fns["mj_RungeKutta"].argtypes = [vp, vp, ci]
    for f in fns.values():
        f.restype = None
    fns["mj_contactForce"] = lib.mj_contactForce
    fns["mj_contactForce"].argtypes = [vp, vp, ci, vp]
    fns["mju_quat2Mat"] = lib.mju_quat2Mat
    fns["mju_quat2Mat"].argtypes = [vp, vp]
    fns["mju_quat2Mat"].restype = None
    off = {k: getattr(layout, k).offset for k in ("narena", "ncon", "time", "qpos", "contact", "warning")}
    try:  # (the split position stage's flag byte: _split_position_api)
        off["flg_energypos"] = _struct("mjData", structs.STRUCTS, stop="flg_energypos").flg_energypos.offset
    except Exception:  # noqa: BLE001 - then no split position stage
        off["flg_energypos"] = -1
    # the layout against the bindings, on a probe with contacts
    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='plane' size='1 1 .1'/><body pos='0 0 .09'><freejoint/>"
        "<geom size='.1'/></body><body pos='.5 0 .09'><freejoint/><geom size='.1'/></body>"
        "</worldbody></mujoco>")
    d = mujoco.MjData(m)
    d.time = 1.25
    for k in range(len(d.warning)):
        d.warning[k].number = 3 + k
    mujoco.mj_forward(m, d)
    a = d._address
    n_warn = len(d.warning)
    warn = np.ctypeslib.as_array((ctypes.c_int32 * (2 * n_warn)).from_address(a + off["warning"]))

    def rd(ct, o):
        return ct.from_address(a + o).value

    ok = (d.ncon == 2 and rd(ctypes.c_int, off["ncon"]) == d.ncon
          and rd(ctypes.c_int64, off["narena"]) == d.narena
          and rd(ctypes.c_double, off["time"]) == d.time
          and rd(ctypes.c_size_t, off["qpos"]) == d.qpos.__array_interface__["data"][0]
          and rd(ctypes.c_size_t, off["contact"]) == contact_address(d)
          and list(warn[1::2]) == [3 + k for k in range(n_warn)])
    if not ok:
        return "the mjData layout from mujoco.introspect does not match the bindings"
    return fns, off["ncon"], off["contact"], off["warning"], n_warn, off["flg_energypos"]


# ---------------------------------------------------------------------------------------------
# The position stage split into its parts: one constraint build per physics step
#
# The jointless roller model edits the contacts after collision (one per wheel, the roller
# frames) and must then build the constraints again; ``mj_fwdPosition`` has already built them
# once from the unedited contacts, a build that is thrown away (~3 us of a ~40 us physics step).
# The split stage calls ``mj_fwdPosition``'s parts itself and builds once, after the edit. Its
# parts are those of MuJoCo 4.1.0's ``mj_fwdPosition``, in its order (read from the library's
# machine code, as the 4.1 source is not public here): clear ``flg_energypos``;
# ``mj_fwdKinematics``; ``mj_crb``; ``mj_tendonArmature``; ``mj_factorM``; ``mj_collision``;
# the two sleep checks (``mj_wakeCollision``, ``mj_wakeEquality``: not exported; each returns 0
# unless ``mjENBL_SLEEP`` is set, so the split stage is used only on models without it);
# ``mj_makeConstraint``; ``mj_island``; ``mj_projectConstraint``; ``mj_transmission``;
# ``mj_effBuild(m, d, integrator == mjINT_DISCRETE, 1)`` -- plus its stage timers, which the
# split stage does not keep (``data.timer`` counts only ``mj_collision``'s own).
# ``mj_tendonArmature`` and ``mj_effBuild`` are exported but not in the public header. Used only
# on that MuJoCo version and after a check at load (:func:`_split_position_api`): on a probe
# model with contacts, a damped hinge and an actuator, the split stage followed by the rest of
# ``mj_step`` gives ``mj_step``'s qpos, qvel, qacc and constraint forces bit for bit.
# ---------------------------------------------------------------------------------------------

_SPLIT_PARTS = ("mj_fwdKinematics", "mj_crb", "mj_tendonArmature", "mj_factorM", "mj_collision",
                "mj_transmission", "mj_effBuild")
_SPLIT_VERSION = "4.1.0"

#: the C functions the compiled kernels call, by their index in :data:`FN` (``_F_<NAME>``)
_FN_NAMES = ("mj_checkPos", "mj_checkVel", "mj_fwdPosition", "mj_sensorPos", "mj_checkAcc", "mj_Euler",
             "mj_implicit", "mj_forward", "mj_forwardSkip", "mj_RungeKutta", "mj_contactForce", "mju_quat2Mat",
             "mj_makeConstraint", "mj_island", "mj_projectConstraint", "mj_comVel") + _SPLIT_PARTS
(_F_CHECKPOS, _F_CHECKVEL, _F_FWDPOSITION, _F_SENSORPOS, _F_CHECKACC, _F_EULER, _F_IMPLICIT, _F_FORWARD,
 _F_FORWARDSKIP, _F_RUNGEKUTTA, _F_CONTACTFORCE, _F_QUAT2MAT, _F_MAKECONSTRAINT, _F_ISLAND,
 _F_PROJECTCONSTRAINT, _F_COMVEL, _F_FWDKINEMATICS, _F_CRB, _F_TENDONARMATURE, _F_FACTORM, _F_COLLISION,
 _F_TRANSMISSION, _F_EFFBUILD, _F_GEMV, _F_DDOT, _F_BLAS64) = range(len(_FN_NAMES) + 3)


_SPLIT_AFTER = ("mj_makeConstraint", "mj_island", "mj_projectConstraint", "mj_transmission")


def _split_position_api(before=_SPLIT_PARTS[:5], after=_SPLIT_AFTER):
    """``None`` when the split position stage is usable, else why not (a string). ``before``,
    ``after``: the parts called before and after the (here empty) contact edit, then
    ``mj_effBuild`` (arguments for the test that the check fails on a wrong split)."""
    import mujoco

    if not isinstance(_C, tuple):
        return "no compiled period"
    if mujoco.__version__ != _SPLIT_VERSION:
        return f"the split is MuJoCo {_SPLIT_VERSION}'s mj_fwdPosition; this is {mujoco.__version__}"
    fns = _C[0]
    if _C[5] < 0 or any(n not in fns for n in _SPLIT_PARTS):
        return "a part of mj_fwdPosition is not exported"
    m = mujoco.MjModel.from_xml_string(
        "<mujoco><option timestep='0.002'/><worldbody><geom type='plane' size='2 2 .1'/>"
        "<body pos='0 0 .12'><freejoint/><geom size='.1'/><body pos='.25 0 0'>"
        "<joint name='h' type='hinge' axis='0 1 0' damping='0.3'/><geom type='capsule' size='.05 .1'/>"
        "</body></body><body pos='.6 0 .09'><freejoint/><geom type='box' size='.1 .1 .1'/></body>"
        "</worldbody><actuator><motor joint='h' gear='2'/></actuator></mujoco>")
    ref, d = mujoco.MjData(m), mujoco.MjData(m)
    flg = (ctypes.c_uint8 * 1).from_address(d._address + _C[5])
    a, b = m._address, d._address
    eb = int(m.opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE)
    for k in range(40):
        for x in (ref, d):
            x.ctrl[:] = 0.5 * np.sin(0.3 * k)
        mujoco.mj_step(m, ref)
        fns["mj_checkPos"](a, b)
        fns["mj_checkVel"](a, b)
        flg.value = 0
        for n in before + after:
            fns[n](a, b)
        fns["mj_effBuild"](a, b, eb, 1)
        mujoco.mj_sensorPos(m, d)
        mujoco.mj_forwardSkip(m, d, int(mujoco.mjtStage.mjSTAGE_POS), 0)
        mujoco.mj_checkAcc(m, d)
        mujoco.mj_Euler(m, d)
        same = all(np.array_equal(getattr(ref, f), getattr(d, f)) for f in ("qpos", "qvel", "qacc", "qfrc_constraint"))
        if not same or ref.ncon != d.ncon or ref.nefc != d.nefc:
            return f"the split position stage differs from mj_fwdPosition on the probe (step {k})"
    if ref.ncon == 0:
        return "the probe made no contact"
    return None


_C = _load_c_api()
_SPLIT_WHY = _split_position_api()
#: whether :func:`advance_jointless` may split the position stage (``MujocoCMD`` uses it on
#: models without ``mjENBL_SLEEP``; see above)
SPLIT_POSITION = _SPLIT_WHY is None


def c_api():
    """``None`` if the compiled period loop is usable, else the reason why not (a string)."""
    return _C if isinstance(_C, str) else None


def data_scalars(data):
    """``(ncon (1,) int32, contact pointer (1,) int64)``: views of the two ``mjData`` fields that
    :func:`advance_current` reads (valid while ``data`` lives)."""
    a = data._address
    ncon = np.ctypeslib.as_array((ctypes.c_int32 * 1).from_address(a + _C[1]))
    cptr = np.ctypeslib.as_array((ctypes.c_int64 * 1).from_address(a + _C[2]))
    return ncon, cptr


def split_args(model, data):
    """``advance_jointless``'s ``sp`` for ``data``: ``(mj_effBuild's integrator flag, (1,) uint8
    view of data.flg_energypos)`` (valid while ``data`` lives; :func:`_split_position_api`)."""
    import mujoco

    flg = np.ctypeslib.as_array((ctypes.c_uint8 * 1).from_address(data._address + _C[5]))
    return int(model.opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE), flg


def warning_numbers(data):
    """``(nwarning,) int32`` view of ``data.warning[k].number`` (valid while ``data`` lives)."""
    a = data._address
    w = np.ctypeslib.as_array((ctypes.c_int32 * (2 * _C[4])).from_address(a + _C[3]))
    return w[1::2]


if isinstance(_C, tuple):
    import numba as _numba

    from numba.core import types as _nt
    from numba.extending import intrinsic as _intrinsic

    def _call_codegen(ret):
        def codegen(context, builder, sig, args):
            fnty = _llvm_ir.FunctionType(_llvm_ir.VoidType() if ret is None else context.get_value_type(ret),
                                         [context.get_value_type(t) for t in sig.args[1:]])
            r = builder.call(builder.inttoptr(args[0], fnty.as_pointer()), args[1:])
            return context.get_dummy_value() if ret is None else r
        return codegen

    @_intrinsic
    def _c2(typingctx, f, a, b):
        """``void f(a, b)``: the C function at address ``f`` (int64)."""
        return _nt.void(f, a, b), _call_codegen(None)

    @_intrinsic
    def _c3(typingctx, f, a, b, c):
        """``void f(a, b, c)``."""
        return _nt.void(f, a, b, c), _call_codegen(None)

    @_intrinsic
    def _c4(typingctx, f, a, b, c, e):
        """``void f(a, b, c, e)``."""
        return _nt.void(f, a, b, c, e), _call_codegen(None)

    @_intrinsic
    def _c12(typingctx, f, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11):
        """``void f(a0, ..., a11)`` (``cblas_dgemv``)."""
        return _nt.void(f, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11), _call_codegen(None)

    @_intrinsic
    def _d5(typingctx, f, a0, a1, a2, a3, a4):
        """``double f(a0, ..., a4)`` (``cblas_ddot``)."""
        return _nt.float64(f, a0, a1, a2, a3, a4), _call_codegen(_nt.float64)

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def wheel_normal_forces(fn, m, d, ncon, cgeom, geom_roller, n_rollers, out, f6):
        """``MujocoCMD.wheel_normal_forces`` compiled: ``out[w] += mj_contactForce(c)[0]`` over
        the roller contacts ``c`` of wheel ``w``, in contact order (the same sums)."""
        for c in range(ncon):
            r = max(geom_roller[cgeom[c, 0]], geom_roller[cgeom[c, 1]])
            if r >= 0:
                _c4(fn[_F_CONTACTFORCE], m, d, np.int32(c), f6.ctypes.data)
                out[r // n_rollers] += f6[0]

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def advance_current(fn, m, d, n_sub, integrator, skip, finish, ints_rf, ncon_ref, cptr_ref, caddr, cgeom, cpos,
                        xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body, roller_dofs, spin_per_vx,
                        inv_b2, wheel_dof, wheel_body, ints, floats, free, damp):
        """``n_sub`` physics steps of ``MujocoCMD.advance`` (``roller_contacts="current"``) in
        one call: per step ``mj_checkPos``, ``mj_checkVel``, ``mj_fwdPosition``,
        ``mj_sensorPos``, :func:`pre_step` on the current contacts, ``mj_forwardSkip(skip)``,
        ``mj_checkAcc`` and the integrator (0 ``mj_Euler``, 1 ``mj_implicit``, 2 RK4).

        ``m``, ``d``: the ``mjModel*``/``mjData*`` addresses; ``caddr``: the contact address that
        ``cgeom``/``cpos`` view (0: unbound). Returns ``n_sub`` when done, or ``-1 - k`` when
        physics step ``k`` found contacts that the views do not cover (after its position
        stage): the caller rebinds the views and finishes that step itself.

        ``finish``: what follows the last step when the loop completes -- 0 nothing, 1
        ``mj_forward``, 2 the rolling-friction torque (:func:`pre_step` with ``ints_rf``, the
        ``ROLLING_FRICTION`` flag alone) then ``mj_forward``: ``MujocoCMD.finish_period``'s calls
        in its order, inside the same GIL-free call (the envs' end of a control period).
        """
        for k in range(n_sub):
            _c2(fn[_F_CHECKPOS], m, d)
            _c2(fn[_F_CHECKVEL], m, d)
            _c2(fn[_F_FWDPOSITION], m, d)
            _c2(fn[_F_SENSORPOS], m, d)
            n = ncon_ref[0]
            if n > 0 and (caddr == 0 or cptr_ref[0] != caddr or n > cgeom.shape[0]):
                return -1 - k
            pre_step(n, cgeom, cpos, xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body,
                     roller_dofs, spin_per_vx, inv_b2, wheel_dof, wheel_body, ints, floats, free, damp)
            _c4(fn[_F_FORWARDSKIP], m, d, np.int32(skip), np.int32(0))
            _c2(fn[_F_CHECKACC], m, d)
            if integrator == 0:
                _c2(fn[_F_EULER], m, d)
            elif integrator == 1:
                _c2(fn[_F_IMPLICIT], m, d)
            else:
                _c3(fn[_F_RUNGEKUTTA], m, d, np.int32(4))
        if finish == 2:
            pre_step(0, cgeom, cpos, xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body,
                     roller_dofs, spin_per_vx, inv_b2, wheel_dof, wheel_body, ints_rf, floats, free, damp)
        if finish:
            _c2(fn[_F_FORWARD], m, d)
        return n_sub


def contact_records(data):
    """``(address, raw (n * stride,) uint8, stride, dist (n,) float64)``: the bytes of ``data``'s
    contact array (as many records as its arena can hold) and a view of each record's ``dist``,
    or ``None`` while it has no contact. Same validity rules as :func:`contact_views`."""
    arena = _contact_arena(data)
    if arena is None:
        return None
    base, raw, stride, n_max = arena
    dist = np.lib.stride_tricks.as_strided(raw.view(np.float64), (n_max,), (stride,))
    return base, raw, stride, dist


def _contact_arena(data):
    """``(address, raw bytes, stride, n_max)`` of ``data``'s contact array (as many records as its
    arena can hold), or ``None`` while it has no contact."""
    c = data.contact
    if len(c.dist) == 0:
        return None
    base = c.dist.__array_interface__["data"][0]
    stride = c.geom.strides[0]
    n_max = max(1, int(data.narena) // stride)
    return base, np.ctypeslib.as_array((ctypes.c_uint8 * (stride * n_max)).from_address(base)), stride, n_max


@jit(inline=True)
def _keep_record(raw, stride, j, c):
    """Keep contact record ``c`` as record ``j`` of the squeezed contact array (``raw``: its
    bytes, ``stride`` per record); returns ``j + 1``. Records before ``c`` are already final, so
    the copy never reads a moved one."""
    if j != c:
        if stride % 8 == 0 and raw.shape[0] % 8 == 0:  # (MuJoCo's records: whole 8-byte words)
            w = raw.view(np.int64)
            s8 = stride // 8
            for k in range(s8):
                w[j * s8 + k] = w[c * s8 + k]
        else:
            for k in range(stride):
                raw[j * stride + k] = raw[c * stride + k]
    return j + 1


@jit(inline=True)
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
        j = _keep_record(raw, stride, j, c)
    return j


@jit
def truncate_roller_contacts(ncon, cgeom, cpos, raw, stride, geom_roller, n_rollers, geom_xpos,
                             geom_xmat, s_max):
    """``MujocoOptions.roller_truncation``: drop every roller contact whose point lies further
    than ``s_max[w]`` (wheel ``w``) from its roller's centre along the roller axis (the geom's x
    axis, ``geom_xmat`` column 0): the part of the barrel beyond a real roller's end. The other
    contacts are kept in their order, the dropped records squeezed out of the contact array in
    place (``raw``: its bytes). Returns the new contact count."""
    j = 0
    for c in range(ncon):
        g = cgeom[c, 0] if geom_roller[cgeom[c, 0]] >= 0 else cgeom[c, 1]
        r = geom_roller[g]
        if r >= 0:
            s = ((cpos[c, 0] - geom_xpos[g, 0]) * geom_xmat[g, 0]
                 + (cpos[c, 1] - geom_xpos[g, 1]) * geom_xmat[g, 3]
                 + (cpos[c, 2] - geom_xpos[g, 2]) * geom_xmat[g, 6])
            if abs(s) > s_max[r // n_rollers]:
                continue
        j = _keep_record(raw, stride, j, c)
    return j


# ---------------------------------------------------------------------------------------------
# wheel_contacts="centred": the idealised Mecanum wheel (a round tread, friction only along the
# roller axis, the roller drag as a viscous force at the contact)


def contact_frame_views(data):
    """``(address, frame (n, 9) float64, friction (n, 5) float64)``: views of ``data``'s contact
    frames and friction coefficients (same validity rules as :func:`contact_views`), or
    ``None`` while it has no contact."""
    arena = _contact_arena(data)
    if arena is None:
        return None
    base, buf, stride, n_max = arena
    c = data.contact

    def view(arr, width):
        off = arr.__array_interface__["data"][0] - base
        return np.lib.stride_tricks.as_strided(buf[off:].view(np.float64), (n_max, width), (stride, 8))

    return base, view(c.frame, 9), view(c.friction, 5)


@jit(inline=True)
def _frame_along(cframe, c, a0, a1, a2):
    """Contact ``c``'s tangents: the first along ``a`` projected on the contact plane (the normal,
    ``cframe[c, 0:3]``, is kept), the second ``normal x t1``."""
    n0 = cframe[c, 0]
    n1 = cframe[c, 1]
    n2 = cframe[c, 2]
    an = a0 * n0 + a1 * n1 + a2 * n2
    a0 -= an * n0
    a1 -= an * n1
    a2 -= an * n2
    s = (a0 * a0 + a1 * a1 + a2 * a2) ** 0.5
    a0 /= s
    a1 /= s
    a2 /= s
    cframe[c, 3] = a0
    cframe[c, 4] = a1
    cframe[c, 5] = a2
    cframe[c, 6] = n1 * a2 - n2 * a1
    cframe[c, 7] = n2 * a0 - n0 * a2
    cframe[c, 8] = n0 * a1 - n1 * a0


@jit
def centre_contacts(ncon, cgeom, cframe, cfric, geom_wheel, pend_xmat, axis, mu_free, cw):
    """Turn the frame of every tread contact so that its first tangent is the wheel's roller
    axis (``axis[w]``, in the non-pitching frame B: x the axle, ``pend_xmat``'s first column,
    y horizontal, z = x cross y; projected on the contact plane) and its second the roller's rolling direction (``normal x t1``), with
    friction ``mu_free`` along the latter. ``geom_wheel``: geom id -> wheel (-1: not a tread).
    ``cw[w]``: the contact index of wheel ``w`` (-1: none). Returns the number of tread
    contacts."""
    for w in range(cw.shape[0]):
        cw[w] = -1
    k = 0
    for c in range(ncon):
        w = max(geom_wheel[cgeom[c, 0]], geom_wheel[cgeom[c, 1]])
        if w < 0:
            continue
        cw[w] = c
        k += 1
        # axis[w] is given in the non-pitching frame B of the paper (x along the axle, y
        # horizontal, z = x cross y), not in the pendulum frame: the roller at the bottom of a
        # wheel does not pitch with the body
        x0, x1, x2 = pend_xmat[0], pend_xmat[3], pend_xmat[6]
        h = (x0 * x0 + x1 * x1) ** 0.5
        y0, y1 = -x1 / h, x0 / h
        z0, z1, z2 = -x2 * y1, x2 * y0, x0 * y1 - x1 * y0
        a0 = x0 * axis[w, 0] + y0 * axis[w, 1] + z0 * axis[w, 2]
        a1 = x1 * axis[w, 0] + y1 * axis[w, 1] + z1 * axis[w, 2]
        a2 = x2 * axis[w, 0] + z2 * axis[w, 2]
        _frame_along(cframe, c, a0, a1, a2)
        cfric[c, 1] = mu_free
    return k


@jit(inline=True)
def _rolling_slip(cpos, cvel, subtree_com, body_rootid, b, c, t0, t1, t2):
    """Body ``b``'s velocity at contact ``c``'s point along ``t`` (MuJoCo's com-based ``cvel``:
    ``v + w x (p - subtree_com[root])``)."""
    rt = body_rootid[b]
    r0 = cpos[c, 0] - subtree_com[rt, 0]
    r1 = cpos[c, 1] - subtree_com[rt, 1]
    r2 = cpos[c, 2] - subtree_com[rt, 2]
    w0, w1, w2 = cvel[b, 0], cvel[b, 1], cvel[b, 2]
    v0 = cvel[b, 3] + w1 * r2 - w2 * r1
    v1 = cvel[b, 4] + w2 * r0 - w0 * r2
    v2 = cvel[b, 5] + w0 * r1 - w1 * r0
    return v0 * t0 + v1 * t1 + v2 * t2


@jit
def roller_drag(cw, cpos, cframe, cvel, subtree_com, body_rootid, wheel_body, xipos, kvr_c, xfrc, add):
    """The roller drag of every wheel in contact: ``F = -kvr_c[w] v_s t2`` at the contact point
    (``t2`` the rolling direction, ``v_s`` the wheel's velocity there along it, from MuJoCo's
    com-based ``cvel``; ``kvr_c = k_vr / r_r^2``, so the power is ``k_vr Omega^2`` with
    ``Omega = v_s / r_r``, eq (7)'s roller dissipation), as ``xfrc`` force and moment about the
    wheel's CoM. ``add``: add the moment to ``xfrc[b, 3:6]`` (it holds this step's
    rolling-friction torque) instead of setting it. A wheel without contact gets no force."""
    for w in range(cw.shape[0]):
        b = wheel_body[w]
        c = cw[w]
        if c < 0:
            for j in range(3):
                xfrc[b, j] = 0.0
                if not add:
                    xfrc[b, 3 + j] = 0.0
            continue
        t0, t1, t2 = cframe[c, 6], cframe[c, 7], cframe[c, 8]
        vs = _rolling_slip(cpos, cvel, subtree_com, body_rootid, b, c, t0, t1, t2)
        f = -kvr_c[w] * vs
        f0, f1, f2 = f * t0, f * t1, f * t2
        q0 = cpos[c, 0] - xipos[b, 0]
        q1 = cpos[c, 1] - xipos[b, 1]
        q2 = cpos[c, 2] - xipos[b, 2]
        m0 = q1 * f2 - q2 * f1
        m1 = q2 * f0 - q0 * f2
        m2 = q0 * f1 - q1 * f0
        xfrc[b, 0] = f0
        xfrc[b, 1] = f1
        xfrc[b, 2] = f2
        if add:
            xfrc[b, 3] += m0
            xfrc[b, 4] += m1
            xfrc[b, 5] += m2
        else:
            xfrc[b, 3] = m0
            xfrc[b, 4] = m1
            xfrc[b, 5] = m2


# ---------------------------------------------------------------------------------------------
# rollers="jointless": the roller geoms fixed to the wheel, a free massless roller emulated by
# each roller contact's friction (mu along the roller axis, MU_FREE across it) and drag


@jit(inline=True)
def roller_contact_frames(ncon, cgeom, cframe, cfric, geom_roller, geom_xmat, mu_free):
    """Turn the frame of every roller contact so that its first tangent is the roller axis (the
    roller geom's x axis, ``geom_xmat`` column 0) projected on the contact plane and its second
    the rolling direction ``normal x t1``, with friction ``mu_free`` along the latter (the
    normal is kept). Returns the number of roller contacts."""
    k = 0
    for c in range(ncon):
        g = cgeom[c, 0] if geom_roller[cgeom[c, 0]] >= 0 else cgeom[c, 1]
        if geom_roller[g] < 0:
            continue
        k += 1
        a0 = geom_xmat[g, 0]
        a1 = geom_xmat[g, 3]
        a2 = geom_xmat[g, 6]
        _frame_along(cframe, c, a0, a1, a2)
        cfric[c, 1] = mu_free
    return k


@jit(inline=True)
def jointless_roller_drag(ncon, cgeom, cpos, cframe, geom_roller, n_rollers, cvel, subtree_com,
                          body_rootid, wheel_body, xipos, kvr_c, xfrc, add, power):
    """The roller drag of every roller contact (after :func:`roller_contact_frames`): ``F =
    -kvr_c[w] v_s t2`` at the contact point (``t2`` the rolling direction, ``v_s`` the wheel's
    velocity there along it, from MuJoCo's com-based ``cvel``; ``kvr_c = k_vr / b^2``: the force
    and power ``k_vr (v_s / b)^2`` of the massless emulation's roller damping), summed per wheel
    into ``xfrc`` (force, and moment about the wheel's CoM). ``add``: add the moments to
    ``xfrc[b, 3:6]`` (it holds this step's rolling-friction torque) instead of setting them.
    ``power[0]``: the drag's power (<= 0), for the measurements."""
    nw = wheel_body.shape[0]
    for w in range(nw):
        b = wheel_body[w]
        for j in range(3):
            xfrc[b, j] = 0.0
            if not add:
                xfrc[b, 3 + j] = 0.0
    pw = 0.0
    for c in range(ncon):
        r = max(geom_roller[cgeom[c, 0]], geom_roller[cgeom[c, 1]])
        if r < 0:
            continue
        w = r // n_rollers
        b = wheel_body[w]
        t0, t1, t2 = cframe[c, 6], cframe[c, 7], cframe[c, 8]
        vs = _rolling_slip(cpos, cvel, subtree_com, body_rootid, b, c, t0, t1, t2)
        f = -kvr_c[w] * vs
        pw += f * vs
        f0, f1, f2 = f * t0, f * t1, f * t2
        q0 = cpos[c, 0] - xipos[b, 0]
        q1 = cpos[c, 1] - xipos[b, 1]
        q2 = cpos[c, 2] - xipos[b, 2]
        xfrc[b, 0] += f0
        xfrc[b, 1] += f1
        xfrc[b, 2] += f2
        xfrc[b, 3] += q1 * f2 - q2 * f1
        xfrc[b, 4] += q2 * f0 - q0 * f2
        xfrc[b, 5] += q0 * f1 - q1 * f0
    power[0] = pw


if isinstance(_C, tuple):
    from cmd_env.mujoco.pair_filter import restore_pairs as _restore_pairs, select_pairs as _select_pairs

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def _filtered(fn, m, d, pf, whole):
        """``mj_fwdPosition`` (``whole``) or ``mj_collision`` alone (the split stage) with the
        roller--floor pair filter (:mod:`cmd_env.mujoco.pair_filter`; ``pf``: its tables,
        ``pair_filter.build_tables``): the model's pair list compacted to the rollers that can
        reach the floor, the stage, the list put back; the stage redone on the full list if a
        dropped roller was within reach of the floor. The plain stage when ``pf[0][0] == 0``."""
        if pf[0][0] != 0:
            _select_pairs(pf[1], pf[2], pf[3], pf[4], pf[5], pf[6], pf[7], pf[8], pf[9], pf[10], pf[12],
                          pf[13], pf[14], pf[15])
        for attempt in range(2):
            if whole:
                _c2(fn[_F_FWDPOSITION], m, d)
            else:
                _c2(fn[_F_COLLISION], m, d)
            if pf[0][0] == 0 or attempt == 1:
                return
            if _restore_pairs(pf[2], pf[3], pf[4], pf[5], pf[6], pf[11], pf[12], pf[13], pf[15], pf[16],
                              pf[17], pf[18]):
                return

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def fwd_position(fn, m, d, pf):
        """``mj_fwdPosition`` with the roller--floor pair filter (:func:`_filtered`)."""
        _filtered(fn, m, d, pf, True)

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def finish_still_current(qpos, ncon_ref, cptr_ref, caddr, cframe, ru):
        """Whether the data still hold the position stage that :func:`advance_jointless`'s last
        finish left (``ru``): the same ``qpos``, contact count, contact array (bound views) and
        first contact frame -- a plain ``mj_forward`` in between, for one, would leave MuJoCo's
        own frames and contacts there, not the edited ones."""
        qs = ru[1]
        for j in range(qpos.shape[0]):
            if qpos[j] != qs[j]:
                return False
        n = ncon_ref[0]
        if n != ru[3][0]:
            return False
        if n == 0:
            return True
        if caddr == 0 or cptr_ref[0] != caddr or n > cframe.shape[0]:
            return False
        fs = ru[2]
        for j in range(9):
            if cframe[0, j] != fs[j]:
                return False
        return True

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def position_to_collision(fn, m, d, pf, sp):
        """The split position stage up to its contacts (see :func:`_split_position_api`):
        ``mj_fwdPosition``'s parts before its constraint build, ``mj_collision`` with the pair
        filter as in :func:`fwd_position` (only the collision is redone: the rest depends on
        ``qpos`` alone). ``sp``: ``(mj_effBuild's flag, (1,) uint8 view of flg_energypos)``
        (:func:`split_args`)."""
        sp[1][0] = 0
        _c2(fn[_F_FWDKINEMATICS], m, d)
        _c2(fn[_F_CRB], m, d)
        _c2(fn[_F_TENDONARMATURE], m, d)
        _c2(fn[_F_FACTORM], m, d)
        _filtered(fn, m, d, pf, False)

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def position_after_collision(fn, m, d, sp):
        """The rest of the split position stage: ``mj_makeConstraint``, ``mj_island``,
        ``mj_projectConstraint``, ``mj_transmission``, ``mj_effBuild``."""
        _c2(fn[_F_MAKECONSTRAINT], m, d)
        _c2(fn[_F_ISLAND], m, d)
        _c2(fn[_F_PROJECTCONSTRAINT], m, d)
        _c2(fn[_F_TRANSMISSION], m, d)
        _c4(fn[_F_EFFBUILD], m, d, np.int32(sp[0]), np.int32(1))

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def advance_jointless(fn, m, d, n_sub, integrator, skip, island, deepest, ncon_ref, cptr_ref, caddr,
                          cgeom, cpos, cdist, raw, stride, cframe, cfric, geom_xmat, mu_free, n_rollers,
                          best, truncate, s_max, geom_xpos, cvel, subtree_com, body_rootid, xipos, kvr_c, power, add,
                          finish, ints_rf, xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body, roller_dofs,
                          spin_per_vx, inv_b2, wheel_dof, wheel_body, ints, floats, free, damp, pf,
                          ro, qpos, qacc, geom_read, f6, forces, R9, w3, alpha3, ro_ints, i, P, V, D, E,
                          split, sp, ru):
        """``n_sub`` physics steps of ``MujocoCMD.advance`` with ``rollers="jointless"`` (and
        ``roller_contacts="current"``) in one GIL-free call -- the Python loop's MuJoCo calls and
        kernels in its order: ``mj_checkPos``, ``mj_checkVel``, ``mj_fwdPosition``; if there are
        contacts: (``truncate``) :func:`truncate_roller_contacts`, (``deepest``)
        :func:`one_contact_per_wheel`, :func:`roller_contact_frames`,
        ``mj_makeConstraint``, ``mj_island`` (``island``), ``mj_projectConstraint``; then
        ``mj_sensorPos``, :func:`pre_step` (rolling friction), ``mj_comVel``,
        :func:`jointless_roller_drag`, ``mj_forwardSkip(skip)``, ``mj_checkAcc``, the
        integrator. Returns ``n_sub``, or ``-1 - k`` when step ``k``'s contacts are not covered
        by the views (after its ``mj_fwdPosition``; the caller finishes that step).

        ``finish``: then ``MujocoCMD.finish_period`` (the envs' end of a control period) in the
        same call: ``mj_fwdPosition``, the same contact work, ``mj_sensorPos``, the
        rolling-friction torque (:func:`pre_step` with ``ints_rf``, no contacts),
        ``mj_comVel``, the drag and ``mj_forwardSkip(skip)`` -- ``MujocoCMD.forward``'s calls in
        its order. ``-1 - n_sub``: the finish's contacts are not covered by the views (after
        its ``mj_fwdPosition``, which the caller may repeat: it depends on ``qpos`` alone); the
        caller runs ``finish_period``. ``pf``: the pair filter's tables (:func:`fwd_position`,
        which stands for every ``mj_fwdPosition``, the finish's included).

        ``split``: every position stage is split (:func:`position_to_collision`, the contact
        work, :func:`position_after_collision`; ``sp`` its arguments), so that the constraints
        are built once, from the edited contacts, instead of in ``mj_fwdPosition`` and again
        after the edit -- the same values (tested against the unsplit stage and the Python loop).
        A step that returns early has had the whole ``mj_fwdPosition`` (the caller's state
        either way).

        ``ru``: the reuse of the last finish's position stage (:func:`finish_still_current`):
        ``(ok, qpos, first contact frame, ncon)`` saved at the end of a finish. The first step of
        the next call skips its position stage and contact work when that finish's are still
        the data's (same ``qpos``, contacts, first contact frame; nothing in between: every
        other writer clears ``ok``) -- the position stage is a function of ``qpos`` and the
        model alone, so its outputs are the same values (tested against the Python loop)."""
        reuse = ru[0][0] == 1
        ru[0][0] = 0
        for k in range(n_sub + (1 if finish else 0)):
            if k < n_sub:
                _c2(fn[_F_CHECKPOS], m, d)
                _c2(fn[_F_CHECKVEL], m, d)
            if k == 0 and reuse and finish_still_current(qpos, ncon_ref, cptr_ref, caddr, cframe, ru):
                n = ncon_ref[0]  # (the finish's position stage and contact work: the same values)
            else:
                if split:
                    position_to_collision(fn, m, d, pf, sp)
                else:
                    fwd_position(fn, m, d, pf)
                n = ncon_ref[0]
                if n > 0:
                    if caddr == 0 or cptr_ref[0] != caddr or n > cgeom.shape[0]:
                        if split:  # (the caller finishes the step from a whole position stage)
                            fwd_position(fn, m, d, pf)
                        return -1 - k
                    if truncate:
                        n = truncate_roller_contacts(n, cgeom, cpos, raw, stride, geom_roller, n_rollers,
                                                     geom_xpos, geom_xmat, s_max)
                        ncon_ref[0] = n
                    if deepest and n >= 2:
                        n = one_contact_per_wheel(n, cgeom, cdist, raw, stride, geom_roller, n_rollers, best)
                        ncon_ref[0] = n
                    roller_contact_frames(n, cgeom, cframe, cfric, geom_roller, geom_xmat, mu_free)
                    if not split:
                        _c2(fn[_F_MAKECONSTRAINT], m, d)
                        if island:
                            _c2(fn[_F_ISLAND], m, d)
                        _c2(fn[_F_PROJECTCONSTRAINT], m, d)
                if split:
                    position_after_collision(fn, m, d, sp)
            _c2(fn[_F_SENSORPOS], m, d)
            if k < n_sub:
                pre_step(n, cgeom, cpos, xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body,
                         roller_dofs, spin_per_vx, inv_b2, wheel_dof, wheel_body, ints, floats, free, damp)
            elif add:  # (the finish: MujocoCMD._apply_rolling_friction)
                pre_step(0, cgeom, cpos, xpos, xmat, qvel, dof_damping, xfrc, geom_roller, roller_body,
                         roller_dofs, spin_per_vx, inv_b2, wheel_dof, wheel_body, ints_rf, floats, free, damp)
            _c2(fn[_F_COMVEL], m, d)
            jointless_roller_drag(n, cgeom, cpos, cframe, geom_roller, n_rollers, cvel, subtree_com,
                                  body_rootid, wheel_body, xipos, kvr_c, xfrc, add, power)
            _c4(fn[_F_FORWARDSKIP], m, d, np.int32(skip), np.int32(0))
            if k == n_sub:
                if ro:  # the env's read-out of the finished period (MujocoCMD.period)
                    r, dof = ro_ints[0], ro_ints[1]
                    wa = read_products(fn, R9, qpos[r + 3:r + 7], qvel[dof + 3:dof + 6], xmat[ro_ints[2]],
                                       qacc[dof + 3:dof + 6], w3, alpha3)
                    for j in range(forces.shape[0]):
                        forces[j] = 0.0
                    wheel_normal_forces(fn, m, d, ncon_ref[0], cgeom, geom_read, n_rollers, forces, f6)
                    read_rows_arith(R9.reshape((3, 3)), qvel[dof:dof + 6], qacc[dof:dof + 6], qpos[r:r + 2], w3, wa,
                                    alpha3, forces, i, P, V, D, E)
                # (this finish's position stage, for the next call's first step)
                qs = ru[1]
                for j in range(qpos.shape[0]):
                    qs[j] = qpos[j]
                ru[3][0] = ncon_ref[0]
                if ncon_ref[0] > 0:
                    fs = ru[2]
                    for j in range(9):
                        fs[j] = cframe[0, j]
                ru[0][0] = 1
                break
            _c2(fn[_F_CHECKACC], m, d)
            if integrator == 0:
                _c2(fn[_F_EULER], m, d)
            elif integrator == 1:
                _c2(fn[_F_IMPLICIT], m, d)
            else:
                _c3(fn[_F_RUNGEKUTTA], m, d, np.int32(4))
        return n_sub


    # the kernel's arguments that stay the same from call to call, in one object: numba checks
    # and unboxes every argument of every call with the GIL held (~0.1 us per argument: ~7 us
    # for advance_jointless's 67 -- serial work in the batch's threads); a StructRef instance is
    # one argument, whose fields the compiled code reads in place. A StructRef rather than a
    # jitclass: a jitclass type names its class object, so no function taking one can be cached
    # (each process compiled the period for ~40 s); a StructRef type is its fields' types
    _STATIC = ("fn", "m", "d", "integrator", "skip", "island", "deepest", "ncon_ref", "cptr_ref")
    _STATIC2 = ("geom_xmat", "mu_free", "n_rollers", "best", "truncate", "s_max", "geom_xpos", "cvel",
                "subtree_com", "body_rootid", "xipos", "kvr_c", "power", "add")
    _STATIC3 = ("ints_rf", "xpos", "xmat", "qvel", "dof_damping", "xfrc", "geom_roller", "roller_body",
                "roller_dofs", "spin_per_vx", "inv_b2", "wheel_dof", "wheel_body", "ints", "floats", "free",
                "damp", "pf")
    _STATIC4 = ("qpos", "qacc", "geom_read", "f6", "forces", "R9", "w3", "alpha3", "ro_ints")
    _STATIC5 = ("split", "sp", "ru", "ctrl", "act", "warn", "wix", "wout", "phi")
    _PACK_FIELDS = _STATIC + _STATIC2 + _STATIC3 + _STATIC4 + _STATIC5

    from numba.experimental import structref as _structref

    @_structref.register
    class JointlessArgsType(_nt.StructRef):
        """The numba type of :class:`JointlessArgs` (its fields' types)."""

        def preprocess_fields(self, fields):
            return tuple((n, _nt.unliteral(t)) for n, t in fields)

    class JointlessArgs(_structref.StructRefProxy):
        """:func:`advance_jointless`'s unchanging arguments (``_PACK_FIELDS``): made by
        :func:`jointless_args`, read by :func:`advance_jointless_packed`."""

    _structref.define_proxy(JointlessArgs, JointlessArgsType, list(_PACK_FIELDS))

    @_numba.njit(cache=True)
    def _make_pack(*values):
        return JointlessArgs(*values)

    def jointless_args(*values):
        """:func:`advance_jointless`'s unchanging arguments (``_PACK_FIELDS``, in its order, the
        first ``fn``: the model's copy of the address table :data:`FN`) as one
        :class:`JointlessArgs` for :func:`advance_jointless_packed` (it keeps the arrays alive)."""
        return _make_pack(*values)

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def period_packed(a, tau, n_sub, caddr, cgeom, cpos, cdist, raw, stride, cframe, cfric, i, P, V, D, E):
        """``MujocoCMD.period``'s compiled part: ``data.ctrl[act] = tau``, the blow-up warning
        count before (``wout[0]``), :func:`advance_jointless_packed` with the finish and the
        read-out, the count after (``wout[1]``), and -- the period done -- the unwrapped heading
        ``phi[0]`` continued from the read-out's orientation matrix (:func:`heading_from`).
        Returns the kernel's result."""
        for k in range(tau.shape[0]):
            a.ctrl[a.act[k]] = tau[k]
        w, ix = a.warn, a.wix
        a.wout[0] = w[ix[0]] + w[ix[1]] + w[ix[2]]
        r = advance_jointless_packed(a, n_sub, caddr, cgeom, cpos, cdist, raw, stride, cframe, cfric, True, True,
                                     i, P, V, D, E)
        a.wout[1] = w[ix[0]] + w[ix[1]] + w[ix[2]]
        if r >= 0:  # the period and its read-out done: the heading from the read-out's matrix
            R9, phi = a.R9, a.phi
            phi[0] = heading_from(phi[0], R9[3], R9[0])
        return r

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def _remainder(x, y):
        """``math.remainder(x, y)`` for finite ``x``, ``y != 0`` (CPython's algorithm; the IEEE
        remainder is exact, so any correct algorithm gives the same double; tested)."""
        absx, absy = abs(x), abs(y)
        m = np.fmod(absx, absy)
        c = absy - m
        if m < c:
            r = m
        elif m > c:
            r = -c
        else:  # (half-way)
            r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
        return math.copysign(1.0, x) * r

    @_numba.njit(nogil=True, error_model="numpy", cache=True, inline="always")
    def heading_from(phi, r3, r0):
        """``MujocoCMD._heading_from``'s update of the unwrapped heading ``phi`` from the root
        orientation matrix's ``R9[3]``, ``R9[0]`` (the same doubles, tested). NaN in, NaN out."""
        d = math.atan2(r3, r0) - phi
        if not math.isfinite(d):
            return phi + d
        return phi + _remainder(d, 2.0 * math.pi)

    @_intrinsic
    def _fetch_add(typingctx, arr, idx, val):
        """``arr[idx] += val`` atomically (an int64 array); returns the value before."""
        def codegen(context, builder, sig, args):
            ary = context.make_array(sig.args[0])(context, builder, args[0])
            return builder.atomic_rmw("add", builder.gep(ary.data, [args[1]]), args[2], "monotonic")
        return _nt.int64(arr, _nt.intp, _nt.int64), codegen

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def period_chunk(items, counter, tau, n_sub, P, V, D, E, res, bad, home, n_threads):
        """``MujocoBatch``'s periods: :func:`period_packed` of env ``j`` (``items[j]``: its pack
        and contact views, ``MujocoCMD._chunk_item``; torques ``tau[j]``; rows ``j`` of ``P``,
        ``V``, ``D``, ``E``), its result in ``res[j]`` and whether MuJoCo flagged a blow-up in
        its period in ``bad[j]`` (its warning counts rose), for every env taken by this thread.
        One GIL-free call per thread and batch step, instead of one Python call per env holding
        the GIL between the envs.

        The envs are split into ``n_threads`` equal segments, each with its own counter
        (``counter[s]``, taken by an atomic fetch-and-add, so an env is stepped by exactly one
        thread). The thread of segment ``home`` takes the envs of its own segment first, then
        those left in the others (in turn): an env is stepped on the same thread from step to
        step while the threads keep pace, so its data stay in that core's cache, and a thread
        that starts late or is slowed takes fewer (measured ~3 % faster per env than one shared
        counter, paired, 2 threads). ``counter[n_threads]``, ``counter[n_threads + 1]``: how many
        envs returned ``res < 0`` and how many blew up (atomically)."""
        n = len(items)
        for k in range(n_threads):
            seg = (home + k) % n_threads
            lo = seg * n // n_threads
            hi = (seg + 1) * n // n_threads
            while True:
                j = lo + _fetch_add(counter, seg, 1)
                if j >= hi:
                    break
                it = items[j]
                a = it[0]
                r = period_packed(a, tau[j], n_sub, it[1], it[2], it[3], it[4], it[5], it[6], it[7], it[8],
                                  j, P, V, D, E)
                res[j] = r
                b = a.wout[1] > a.wout[0]
                bad[j] = b
                if r < 0:
                    _fetch_add(counter, n_threads, 1)
                if b:
                    _fetch_add(counter, n_threads + 1, 1)

    def _borrowed(context, builder, ty, val):
        if isinstance(ty, _nt.Array):
            ary = context.make_array(ty)(context, builder, val)
            ary.meminfo = ary.meminfo.type(None)
            return ary._getvalue()
        if isinstance(ty, _nt.BaseTuple):
            return context.make_tuple(builder, ty, [_borrowed(context, builder, t, builder.extract_value(val, j))
                                                    for j, t in enumerate(ty)])
        return val

    @_intrinsic
    def _borrow(typingctx, x):
        """``x`` (an array, a tuple of them, nested, or anything else: unchanged) with every
        array's NRT meminfo pointer set to NULL: the same data, shape and strides, owned by
        nobody. numba counts references on every array it copies into a variable -- an atomic
        add and subtract on the array's meminfo, at every call of an inlined function, every
        tuple item read, every field read -- and on a NULL meminfo that is a test and no count.
        Only for values that something else keeps alive while the result is used (the pack's
        fields, the caller's arguments: :func:`advance_jointless_packed`)."""
        def codegen(context, builder, sig, args):
            return _borrowed(context, builder, sig.args[0], args[0])
        return x(x), codegen

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def advance_jointless_packed(a, n_sub, caddr, cgeom, cpos, cdist, raw, stride, cframe, cfric, finish, ro,
                                 i, P, V, D, E):
        """:func:`advance_jointless` with its unchanging arguments in ``a``
        (:func:`jointless_args`): the same call, ~17 arguments to check instead of 67; every
        array passed on borrowed (:func:`_borrow`: ``a`` and the caller keep them alive for the
        call), so that the kernel's loop counts no references."""
        return advance_jointless(*_borrow((a.fn, a.m, a.d, n_sub, a.integrator, a.skip, a.island, a.deepest, a.ncon_ref,
                                 a.cptr_ref, caddr, cgeom, cpos, cdist, raw, stride, cframe, cfric, a.geom_xmat,
                                 a.mu_free, a.n_rollers, a.best, a.truncate, a.s_max, a.geom_xpos, a.cvel,
                                 a.subtree_com, a.body_rootid, a.xipos, a.kvr_c, a.power, a.add, finish,
                                 a.ints_rf, a.xpos, a.xmat, a.qvel, a.dof_damping, a.xfrc, a.geom_roller,
                                 a.roller_body, a.roller_dofs, a.spin_per_vx, a.inv_b2, a.wheel_dof,
                                 a.wheel_body, a.ints, a.floats, a.free, a.damp, a.pf, ro, a.qpos, a.qacc,
                                 a.geom_read, a.f6, a.forces, a.R9, a.w3, a.alpha3, a.ro_ints, i, P, V, D, E,
                                 a.split, a.sp, a.ru)))


# ---------------------------------------------------------------------------------------------
# numpy's own BLAS, called from compiled code: the read-out's three small products
#
# ``MujocoCMD.read_rows`` computes ``R @ w_local``, ``w @ axle`` and ``R_xmat @ alpha`` with numpy
# (the rounding of ``get_state``/``body_acceleration``: numpy's ``matmul`` calls ``cblas_dgemv`` /
# ``cblas_ddot`` of the OpenBLAS it ships, whose kernels round differently from a plain loop).
# The compiled read-out calls those same functions of the same library (``numpy.libs``), through
# ctypes function pointers, so its values are numpy's bit for bit; checked at load against numpy
# on random operands with the read-out's layouts (a 3x3 C-contiguous matrix times a contiguous
# 3-vector, a contiguous vector dot a column of a 3x3 matrix). Not available (``BLAS`` is None,
# the read-out keeps numpy): no such library (another numpy build), or the check fails.
# ---------------------------------------------------------------------------------------------


def _load_blas():
    libdir = _os.path.join(_os.path.dirname(np.__file__), _os.pardir, "numpy.libs")
    for path in sorted(_glob.glob(_os.path.join(libdir, "libscipy_openblas*.so*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for gname, dname, it in (("scipy_cblas_dgemv64_", "scipy_cblas_ddot64_", ctypes.c_int64),
                                 ("scipy_cblas_dgemv", "scipy_cblas_ddot", ctypes.c_int)):
            try:
                gemv, ddot = getattr(lib, gname), getattr(lib, dname)
            except AttributeError:
                continue
            vp, dbl = ctypes.c_void_p, ctypes.c_double
            gemv.restype = None
            gemv.argtypes = [ctypes.c_int, ctypes.c_int, it, it, dbl, vp, it, vp, it, dbl, vp, it]
            ddot.restype = dbl
            ddot.argtypes = [it, vp, it, vp, it]
            rng = np.random.default_rng(12345)
            ok = True
            for _ in range(2000):
                A = rng.standard_normal((3, 3)) * rng.uniform(1e-3, 1e3)
                x = rng.standard_normal(3)
                y = np.empty(3)
                gemv(101, 111, 3, 3, 1.0, A.ctypes.data, 3, x.ctypes.data, 1, 0.0, y.ctypes.data, 1)
                col = A[:, 0]
                if not (np.array_equal(y, A @ x)
                        and ddot(3, y.ctypes.data, 1, A.ctypes.data, 3) == float(y @ col)):
                    ok = False
                    break
            if ok:
                return gemv, ddot
    return None


BLAS = _load_blas() if isinstance(_C, tuple) else None

if isinstance(_C, tuple):

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def _gemv3(fn, A, x, y):
        """``y = A @ x`` (A 3x3 C-contiguous) by numpy's ``cblas_dgemv`` (its integer width:
        ``fn[_F_BLAS64]``)."""
        if fn[_F_BLAS64]:
            _c12(fn[_F_GEMV], np.int32(101), np.int32(111), np.int64(3), np.int64(3), 1.0, A.ctypes.data,
                 np.int64(3), x.ctypes.data, np.int64(1), 0.0, y.ctypes.data, np.int64(1))
        else:
            _c12(fn[_F_GEMV], np.int32(101), np.int32(111), np.int32(3), np.int32(3), 1.0, A.ctypes.data,
                 np.int32(3), x.ctypes.data, np.int32(1), 0.0, y.ctypes.data, np.int32(1))

    @_numba.njit(nogil=True, error_model="numpy", cache=True)
    def read_products(fn, R9, quat, qv_ang, xmat_pend, qa_ang, w, alpha) -> float:
        """``R9 = mju_quat2Mat(quat)``, ``w = R @ qv_ang``, ``alpha = R_xmat @ qa_ang`` and the
        return value ``w @ R[:, 0]``: ``MujocoCMD.read_rows``' numpy calls, through the same
        MuJoCo and BLAS functions (so the same values). Never called without numpy's BLAS
        (``advance_jointless``'s ``ro`` is then False)."""
        if fn[_F_GEMV] == 0:
            raise RuntimeError("numpy's BLAS is not available for the compiled read-out")
        _c2(fn[_F_QUAT2MAT], R9.ctypes.data, quat.ctypes.data)
        _gemv3(fn, R9, qv_ang, w)
        _gemv3(fn, xmat_pend, qa_ang, alpha)
        if fn[_F_BLAS64]:
            return _d5(fn[_F_DDOT], np.int64(3), w.ctypes.data, np.int64(1), R9.ctypes.data, np.int64(3))
        return _d5(fn[_F_DDOT], np.int32(3), w.ctypes.data, np.int32(1), R9.ctypes.data, np.int32(3))


def _address(f) -> int:
    return ctypes.cast(f, ctypes.c_void_p).value or 0


def _function_table():
    """:data:`FN`: the C functions' addresses in this process (0: not available), in the order
    of ``_FN_NAMES``, then numpy's ``cblas_dgemv`` / ``cblas_ddot`` and whether their integers
    are 64-bit."""
    fns = _C[0]
    t = [_address(fns[n]) if n in fns else 0 for n in _FN_NAMES]
    if BLAS is None:
        t += [0, 0, 0]
    else:
        t += [_address(BLAS[0]), _address(BLAS[1]), int(BLAS[0].argtypes[2] is ctypes.c_int64)]
    return np.array(t, dtype=np.int64)


#: the compiled kernels' C functions, by address (their first argument ``fn``): the addresses
#: change from process to process, so they are data, not constants compiled in -- which is what
#: lets the kernels be cached on disk (``cache=True``) instead of compiled in every process
FN = _function_table() if isinstance(_C, tuple) else None
