"""``MujocoCMD``: the roller model of a CMD as a steppable simulator with the analytic state API.

Torque limits: ``step(tau)`` writes ``tau`` into ``data.ctrl``; the motors have
``ctrlrange = [-tau_max, tau_max]`` with ``ctrllimited``, so MuJoCo clips every torque to
``+-tau_max``: what reaches the wheel is :meth:`MujocoCMD.applied_torque` (the torque
actually applied -- report that one). The clipping is the
actuator's, documented, not silent: :attr:`MujocoCMD.last_clipped` says whether it happened.
Non-finite torques raise :class:`StateShapeError`.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

import mujoco

from cmd_env._notice import CompileNotice
from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model.kinematics import body_to_inertial, inverse_kinematics
from cmd_env.model.params import CMDParams
from cmd_env.model.validation import check_last_dim
from cmd_env.mujoco import _fast
from cmd_env.mujoco.bridge import (_axle_height, _pitch_from_qpos, body_frame_acceleration, qpos_qvel_to_state,
                                   roll_from_qpos, set_analytic_pose, state_to_qpos_qvel)
from cmd_env.mujoco.builder import DEFAULT_N_ROLLERS, MU_FREE, BuiltModel, MujocoOptions, build, roller_geometries
from cmd_env.mujoco.sensors import CMDSensors

__all__ = ["MujocoCMD", "set_analytic_pose"]

#: measured static contact penetration per (params, n_rollers, options): deterministic, so each
#: model is settled once per process (construction cost)
_PENETRATION: dict = {}

_STAGE_POS = int(mujoco.mjtStage.mjSTAGE_POS)

#: MuJoCo's warnings of a numerical blow-up (it resets the data when one occurs)
_BAD_WARNINGS = tuple(int(k) for k in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                                       mujoco.mjtWarning.mjWARN_BADQPOS))


_read_rows = _fast.read_rows_arith  # (the read-out's arithmetic: cmd_env/mujoco/_fast.py)



#: the entry points whose first call in a process may compile the MuJoCo kernels (numba, cached
#: on disk: ~30-50 s after an install or an edit of cmd_env, ~0.1 s to load afterwards): that
#: call runs under a :class:`~cmd_env._notice.CompileNotice`, so a first reset or step that
#: compiles says so instead of looking like a hang; a set lookup per call afterwards
_RESET, _ADVANCE = "reset of a MuJoCo model", "physics steps of a MuJoCo model"
_PERIOD, _BATCH = "control period of a MuJoCo model", "step of a MuJoCo batch"
_SEEN = CompileNotice.seen
_NO_NOTICE = contextlib.nullcontext()


def _notice(what: str) -> CompileNotice:
    return CompileNotice(what, kernels="the MuJoCo kernels")


class MujocoCMD:
    """MuJoCo roller model of the CMD described by ``params``.

    Args:
        params: the physical parameters (same object the analytic model uses).
        n_rollers: passive rollers per wheel (>= 3; default 12).
        timestep: physics step [s] (default :class:`MujocoOptions`' 2 ms).
        **options: any other :class:`MujocoOptions` field (contact settings etc.).
    """

    def __init__(self, params: CMDParams, n_rollers: int = DEFAULT_N_ROLLERS, timestep: float | None = None,
                 **options):
        self.options = MujocoOptions.from_kwargs(timestep=timestep, **options)
        self.built: BuiltModel = build(params, n_rollers, self.options)
        self.params = params
        self.model: mujoco.MjModel = self.built.model
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self.index = self.built.index
        self.geometries = roller_geometries(self.built)
        self.sensors = CMDSensors(self.built, self.data)
        # last_clipped lives in this buffer (MujocoBatch makes it a view of its clip flags, which
        # its compiled torque check writes: no per-env Python work per step)
        self._clip_buf = np.zeros(1, dtype=np.bool_)
        # the unwrapped heading (_phi) lives in this buffer, which the compiled period updates
        # in place (_fast.period_packed)
        self._phi_buf = np.zeros(1)
        # MujocoBatch's flag that some env's chunk item changed (set by _drop_ci), or None
        self._batch_dirty = None
        self._torque_rf = self.options.rolling_friction == "torque" and params.k_rw > 0
        # rollers="jointless": no roller joints; the roller contacts' frames are turned and the
        # roller drag applied after every collision stage (_jointless_contacts)
        self._jointless = self.options.rollers == "jointless"
        self._massless = (self.options.roller_spin == "massless" and params.k_vr > 0
                          and not self._jointless)
        self._current = self.options.roller_contacts == "current"
        # wheel_contacts="deepest": one load-carrying contact per wheel (_select_contacts);
        # "centred": the tread contacts' frames turned, roller drag applied (_centre_contacts)
        self._centred = self.options.wheel_contacts == "centred"
        self._one = self.options.wheel_contacts == "deepest" or self._centred or self._jointless
        self._island = not (self.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_ISLAND))
        self._jl_pack = None  # (the compiled period's unchanging arguments: _jointless_pack)
        self._rc = None  # (_write_reset_state's constants: _reset_constants)
        self._ci = None  # (_chunk_item's cache)
        self._split = bool(_fast.SPLIT_POSITION and self._jointless and not (
            self.model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP)))
        self._best = np.zeros(params.n_w, dtype=np.int64)
        self._integrate = {"euler": mujoco.mj_Euler, "implicit": mujoco.mj_implicit,
                           "implicitfast": mujoco.mj_implicit,
                           "rk4": lambda m, d: mujoco.mj_RungeKutta(m, d, 4)}[self.options.integrator]
        idx = self.index
        self._roller_dofs = idx.roller_dof.ravel()
        # geom id -> flat roller index (-1: not a roller)
        self._geom_roller = np.full(self.model.ngeom, -1, dtype=np.int64)
        self._geom_roller[idx.roller_geoms.ravel()] = np.arange(idx.roller_geoms.size)
        # eq (7) rate per unit v_x of every roller (flat, wheel-major): 1 / (b sin alpha_i)
        b = np.array([g.b for g in self.geometries])
        self._spin_per_vx = np.repeat(1.0 / (b * np.sin(params.alpha_arr)), idx.n_rollers)
        self._free = np.ones(idx.roller_geoms.size, dtype=bool)
        self._damp = np.zeros(idx.roller_geoms.size)
        self._roller_body = self.model.geom_bodyid[idx.roller_geoms.ravel()]
        self._inv_b2 = np.repeat(1.0 / b**2, idx.n_rollers)
        # geom id -> a flat roller index of its wheel, for the per-wheel contact readers
        # (wheel_normal_forces): the rollers, and for "centred" the treads
        self._geom_read = self._geom_roller
        if self._centred:
            self._geom_wheel = np.full(self.model.ngeom, -1, dtype=np.int64)
            self._geom_wheel[idx.tread_geoms] = np.arange(params.n_w)
            self._geom_read = self._geom_roller.copy()
            self._geom_read[idx.tread_geoms] = np.arange(params.n_w) * idx.n_rollers
            self._roller_axis = np.c_[np.cos(params.alpha_arr), np.sin(params.alpha_arr), np.zeros(params.n_w)]
            self._kvr_c = params.k_vr / b**2
            self._cw = np.full(params.n_w, -1, dtype=np.int64)
            self._wheel_bodies = idx.wheel_bodies.astype(np.int64)
        if self._jointless:
            self._kvr_c = params.k_vr / b**2
            self._wheel_bodies = idx.wheel_bodies.astype(np.int64)
            self._deepest = self.options.wheel_contacts == "deepest"
            #: power of the last applied roller drag [W] (<= 0)
            self.roller_drag_power = np.zeros(1)
        # roller_truncation: a roller contact beyond (1 + m) s_h along its roller's axis is
        # dropped (_truncate_contacts), per wheel
        self._truncate = self.options.roller_truncation is not None
        self._s_max = np.array([(1.0 + (self.options.roller_truncation or 0.0)) * g.handover_axial()
                                for g in self.geometries])
        self._bind_buffers()
        self.z_offset = 0.0
        self._phi = 0.0
        key = (params, n_rollers, self.options)
        if key not in _PENETRATION:
            _PENETRATION[key] = self._static_penetration()
        self.z_offset = _PENETRATION[key]
        self.reset()

    # ------------------------------------------------------------------ properties
    @property
    def last_clipped(self) -> bool:
        """Whether the last :meth:`step` (or batch step) commanded some ``|tau_i| > tau_max``,
        which the motors' ``ctrlrange`` clipped (:meth:`applied_torque` is what they applied)."""
        return bool(self._clip_buf[0])

    @last_clipped.setter
    def last_clipped(self, value: bool) -> None:
        self._clip_buf[0] = value

    @property
    def _phi(self) -> float:
        """The unwrapped heading [rad] (:meth:`get_state` ``(unwrap=True)``)."""
        return float(self._phi_buf[0])

    @_phi.setter
    def _phi(self, value: float) -> None:
        self._phi_buf[0] = value

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def n_w(self) -> int:
        return self.params.n_w

    @property
    def time(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Upright at the origin, at rest, wheel and roller angles zero."""
        mujoco.mj_resetData(self.model, self.data)
        self.last_clipped = False
        self.set_state(np.zeros(4), np.zeros(4))

    def reset_to(self, p, v, rows=None) -> None:
        """:meth:`reset` then :meth:`set_state` ``(p, v, rows)``, without the upright state in
        between (``mj_resetData`` leaves the pose at zero, which is what :meth:`reset`'s
        ``set_state`` writes: the same data bit for bit, tested; one ``set_state`` fewer, what
        an env reset costs)."""
        mujoco.mj_resetData(self.model, self.data)
        self.last_clipped = False
        if self._write_reset_state(p, v):
            self._state_changed(rows)
        else:
            self.set_state(p, v, rows)

    def _write_reset_state(self, p, v) -> bool:
        """:meth:`set_state`'s writes of ``(p, v)`` on data just reset, in one compiled call
        (:func:`cmd_env.mujoco._fast.write_reset_state`: the bridge's values bit for bit) for a
        model without roller joints (the envs' ``rollers="jointless"``); returns
        False, writing nothing, where it does not apply (then :meth:`set_state` does it all).
        ``mj_resetData`` has zeroed ``qacc_warmstart`` already. ~5x faster than the bridge:
        every env reset of the batched backend goes through here, on the calling thread."""
        rc = self._rc
        if rc is None or rc[-1] != self.z_offset:
            rc = self._rc = self._reset_constants()
            if rc is None:
                return False
        p = check_last_dim(p, 4, "p", finite=True)
        v = check_last_dim(v, 4, "v", finite=True)
        if p.ndim != 1 or v.ndim != 1:
            return False
        phi = float(p[2])
        vx, vy, phid, _ = v.tolist()  # (the bridge's calls on the bridge's operands)
        xd, yd = body_to_inertial(phi, vx, vy)
        wheel_rates = inverse_kinematics(np.array([vx, vy, phid]), self.built.params)
        d = self.data
        if not _fast.write_reset_state(d.qpos, d.qvel, *rc[:-1], p, v, xd, yd, wheel_rates):
            return False
        self._phi = phi
        return True

    def _reset_constants(self):
        """``(qpos0, root qpos, root dof, wheel qpos, wheel dofs, suspension qpos, suspension dofs,
        absolute wheel angles, axle height, z_offset)`` of :meth:`_write_reset_state`: what
        ``bridge.pose_to_qpos`` computes from ``qpos0`` (the data's pose after ``mj_resetData``),
        or None for a model with roller joints."""
        idx = self.index
        if idx.roller_dof.size:
            return None
        qpos0 = self.model.qpos0.copy()
        r = idx.root_qpos
        theta_abs = qpos0[idx.wheel_qpos] + _pitch_from_qpos(qpos0, r)
        z = _axle_height(self.built, theta_abs, self.geometries) + self.z_offset
        ints = [np.asarray(a, dtype=np.int64).ravel() for a in (idx.wheel_qpos, idx.wheel_dof, idx.susp_qpos,
                                                                 idx.susp_dof)]
        return (qpos0, r, idx.root_dof, *ints, theta_abs, z, self.z_offset)

    def _static_penetration(self, t_settle: float = 0.3) -> float:
        """Axle height at rest minus the roller envelope [m] (negative: contact penetration).

        Measured once at construction: the robot is set upright at rest on the floor, held
        upright and level by stiff PD torques about the axle and the roll axis, and settled
        for ``t_settle``. ``set_state``
        then starts every state at this height, so no drop transient follows it.
        """
        mujoco.mj_resetData(self.model, self.data)
        self.set_state(np.zeros(4), np.zeros(4))
        env = self.sensors.base_height()
        b = self.index.pendulum_body
        d = self.index.root_dof
        roll_int = 0.0
        for _ in range(int(round(t_settle / self.dt))):
            th, thd = self.sensors.pitch(), self.sensors.pitch_rate()
            R = self.data.xmat[b].reshape(3, 3)
            axle = R[:, 0]
            # and level about the roll axis n = axle x e_z (a design whose CoM lies outside its
            # wheels would tip over during the settle and measure a wrong height)
            n = np.cross(axle, [0.0, 0.0, 1.0])
            n /= np.linalg.norm(n)
            roll, roll_rate = self.roll(), float((R @ self.data.qvel[d + 3 : d + 6]) @ n)
            roll_int += roll * self.dt
            self.data.xfrc_applied[b, 3:6] = ((-60.0 * th - 3.0 * thd) * axle
                                              - (60.0 * roll + 3.0 * roll_rate + 1200.0 * roll_int) * n)
            self._plain_step()
        z = self.sensors.base_height()
        self.data.xfrc_applied[:] = 0
        return float(z - env)

    def set_state(self, p, v, rows=None) -> None:
        """Analytic ``(p, v)`` -> qpos/qvel (wheels/rollers consistent with no slip), mj_forward.

        ``p[2]`` (heading) may be any real number: it is kept as the start of the unwrapped
        heading that :meth:`get_state` ``(unwrap=True)`` continues.

        ``rows``: ``(i, P, V, D, E)``: then also :meth:`read_rows` ``(i, P, V, D, E)`` of the new
        state (the batched backend's rows). Where the period is one compiled call
        (``_period_packed``), :meth:`forward` and the read-out are one too: the kernel's finish
        with no physics step before it (``_fast.advance_jointless_packed(n_sub=0)``: the same
        MuJoCo calls in the same order as :meth:`forward`, and the read-out of :meth:`period`;
        the same data and rows bit for bit, tested) -- or, when the new state's contacts are not
        covered by the bound views, :meth:`forward` and :meth:`read_rows`.
        """
        self._phi = float(np.asarray(p, dtype=float).reshape(-1)[2]) if np.size(p) == 4 else 0.0
        d = self.data
        state_to_qpos_qvel(self.built, d.qpos, d.qvel, p, v, self.geometries, self.z_offset)
        d.qacc_warmstart[:] = 0
        self._state_changed(rows)

    def _state_changed(self, rows=None) -> None:
        """:meth:`set_state`'s end: ``mj_forward`` of the new ``qpos``/``qvel`` (and the rows)."""
        if rows is not None and self._period_packed:
            self._ru[0][0] = 0  # (as forward() does: nothing of the last finish is reused)
            pack = self._jl_pack
            if pack is None:
                pack = self._jointless_pack()
            with _NO_NOTICE if _RESET in _SEEN else _notice(_RESET):  # (a first reset may compile it)
                k = _fast.advance_jointless_packed(pack, 0, *self._kernel_views(), True, True, *rows)
            if k >= 0:
                return
        self.forward()
        if rows is not None:
            self.read_rows(*rows)

    def get_state(self, unwrap: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(p (4,), v (4,))`` in analytic coordinates.

        ``unwrap=False``: heading ``phi`` in ``(-pi, pi]`` (from the axle direction).
        ``unwrap=True``: the continuous heading, continued from the value passed to
        :meth:`set_state` through every :meth:`step` (tracked after each call; exact as long
        as one call turns the robot by less than pi, i.e. ``|phi_dot| n_substeps dt < pi``).
        """
        p, v = qpos_qvel_to_state(self.built, self.data.qpos, self.data.qvel)
        if unwrap:
            p[2] = self._phi
        return p, v

    def _track_heading(self) -> None:
        # the heading of qpos_qvel_to_state (atan2 of the axle's floor projection), alone
        mujoco.mju_quat2Mat(self._R9, self._quat)
        self._heading_from(self._R9)

    def _heading_from(self, R9) -> None:
        """Continue the unwrapped heading from the root orientation matrix ``R9`` (9,) of the
        current ``qpos`` (the axle's floor projection)."""
        self._phi += math.remainder(math.atan2(R9[3], R9[0]) - self._phi, 2.0 * math.pi)

    # ------------------------------------------------------------------ stepping
    def step(self, tau, n_substeps: int = 1) -> None:
        """Hold wheel torques ``tau`` (n_w,) [N m] for ``n_substeps`` physics steps."""
        tau = check_last_dim(tau, self.n_w, "tau")
        if tau.ndim != 1:
            raise StateShapeError(f"tau must have shape ({self.n_w},); got {tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise StateShapeError("tau contains NaN or inf")
        if isinstance(n_substeps, bool) or not isinstance(n_substeps, (int, np.integer)) or n_substeps < 1:
            raise ParameterError("n_substeps", n_substeps, "an integer >= 1")
        tmax = self.params.tau_max
        self.last_clipped = bool(np.any(np.abs(tau) > tmax))
        self.data.ctrl[self.index.actuators] = tau
        self.advance(int(n_substeps))

    def advance(self, n_substeps: int, finish: bool = False) -> None:
        """``n_substeps`` physics steps (each :meth:`pre_step` + ``mj_step``) at the current
        ``data.ctrl``, then the heading update; no checks (:meth:`step` checks). What
        :meth:`step` and the batched backend's threads run. ``finish=True``: then
        :meth:`finish_period` too (the envs' control period) -- with the compiled period inside
        the same GIL-free call, otherwise after it; the same calls in the same order either way."""
        if _ADVANCE not in _SEEN:
            with _notice(_ADVANCE):
                return self.advance(n_substeps, finish)
        m, d = self.model, self.data
        if self._jointless and self._compiled and self._current:  # (the kernel keeps _ru itself)
            if self._advance_jointless_compiled(n_substeps, finish):
                self._track_heading()  # (finish_period does not move qpos: same heading)
                return
        elif self._one:
            self._advance_one_contact(n_substeps)
        elif self._flags and self._current and self._compiled:
            if self._advance_compiled(n_substeps, finish):
                self._track_heading()  # (finish_period does not move qpos: same heading)
                return
        elif self._flags and self._current:
            # roller_contacts="current": mj_step split at the position stage (mj_step is
            # checkPos, checkVel, forward, checkAcc, integrator), the per-step work in between
            self._check_contacts()
            kern, args, skip, integrate = _fast.pre_step, self._args, _STAGE_POS, self._integrate
            for _ in range(n_substeps):
                mujoco.mj_checkPos(m, d)
                mujoco.mj_checkVel(m, d)
                mujoco.mj_fwdPosition(m, d)
                mujoco.mj_sensorPos(m, d)
                n = d.ncon
                if n and self._cview is None:
                    self._check_contacts()
                kern(n, self._cgeom, self._cpos, *args)
                mujoco.mj_forwardSkip(m, d, skip, 0)
                mujoco.mj_checkAcc(m, d)
                integrate(m, d)
        elif self._flags:
            self._check_contacts()
            kern, args = _fast.pre_step, self._args
            for _ in range(n_substeps):
                n = d.ncon
                if n and self._cview is None:
                    self._check_contacts()
                kern(n, self._cgeom, self._cpos, *args)
                mujoco.mj_step(m, d)
        else:
            for _ in range(n_substeps):
                mujoco.mj_step(m, d)
        self._track_heading()
        if finish:
            self.finish_period()

    def _advance_compiled(self, n_substeps: int, finish: bool = False) -> bool:
        """:meth:`advance`'s ``roller_contacts="current"`` loop as one compiled, GIL-free call
        (:func:`cmd_env.mujoco._fast.advance_current`: the same MuJoCo functions in the same
        order, called from numba). When a physics step finds contacts that the contact views do
        not cover (the first contact of a model, or MuJoCo moved its contact array) the call
        returns after that step's position stage; the step is finished here and the loop
        resumed. ``finish``: :meth:`finish_period` after the last step, in the compiled call
        when that call completes the period; returns whether it did (else the caller runs it)."""
        m, d = self.model, self.data
        kern, args, integrate = _fast.advance_current, self._args, self._integrate
        fin = (2 if self._torque_rf else 1) if finish else 0
        left = n_substeps  # (the views' address is checked by the kernel, at every step)
        while left:
            k = kern(self._fn, self._m_addr, self._d_addr, left, self._icode, _STAGE_POS, fin, self._ints_rf,
                     self._ncon_ref, self._cptr_ref, self._cview or 0, self._cgeom, self._cpos, *args)
            if k >= 0:
                return finish
            self._check_contacts()  # (rebinds: the step's contacts are there)
            _fast.pre_step(d.ncon, self._cgeom, self._cpos, *args)
            mujoco.mj_forwardSkip(m, d, _STAGE_POS, 0)
            mujoco.mj_checkAcc(m, d)
            integrate(m, d)
            left -= -k  # the -1 - k steps before it and this one
        return False

    @property
    def split_position(self) -> bool:
        """Whether the compiled period splits the position stage to build the constraints once
        (``_fast.advance_jointless``'s ``split``; MuJoCo 4.1.0, models without sleep): the same
        trajectory either way (tested); False keeps ``mj_fwdPosition`` whole, so that MuJoCo's
        position-stage timers run (``benchmarks/mujoco_stages.py``)."""
        return self._split

    @split_position.setter
    def split_position(self, value: bool) -> None:
        if value and not _fast.SPLIT_POSITION:
            raise ParameterError(f"split_position: not available here ({_fast._SPLIT_WHY})")
        self._split = bool(value)
        self._jl_pack = None
        self._drop_ci()

    def _jointless_pack(self):
        """:func:`cmd_env.mujoco._fast.advance_jointless`'s unchanging arguments as one object
        (:func:`cmd_env.mujoco._fast.jointless_args`), made on first use after the buffers are
        bound (:meth:`_bind_buffers`) or ``split_position`` is set."""
        if self._jl_pack is None:
            self._jl_pack = _fast.jointless_args(
                self._fn, self._m_addr, self._d_addr, self._icode, _STAGE_POS, self._island, self._deepest, self._ncon_ref,
                self._cptr_ref, *self._jl_args, self._ints_rf, *self._args, self._pf, *self._ro_args,
                self._split, self._sp, self._ru, self.data.ctrl, np.asarray(self._act, dtype=np.int64), self._warn_ref,
                np.array(_BAD_WARNINGS, dtype=np.int64), self._wout, self._phi_buf)
        return self._jl_pack

    def _frame_views(self):
        """``(contact address, frames (ncon, 9), friction (ncon, 5))`` views of the bound
        contacts (:func:`cmd_env.mujoco._fast.contact_frame_views`), made again when the
        contact views were rebound (:meth:`_check_contacts`)."""
        if self._fview is None or self._fview[0] != self._cview:
            self._fview = _fast.contact_frame_views(self.data)
        return self._fview

    def _kernel_views(self):
        """The compiled period's contact-view arguments ``(contact address or 0, geom pairs,
        positions, distances, raw records, record stride, frames, friction)``: the bound views,
        or placeholders of their types while there is no contact (never read then)."""
        cv = self._cview
        kv = self._kv
        if kv is not None and kv[0] == cv:  # (they change only with the binding: _check_contacts)
            return kv[1]
        if cv is None:
            views = (0, self._cgeom, self._cpos, *self._jl_rec_ph, *self._jl_frame_ph)
        else:
            fv = self._frame_views()
            views = (cv, self._cgeom, self._cpos, self._cdist, self._craw, self._cstride, fv[1], fv[2])
        self._kv = (cv, views)
        return views

    def _advance_jointless_compiled(self, n_substeps: int, finish: bool = False, rows=None, first=None) -> bool:
        """:meth:`_advance_one_contact`'s loop for ``rollers="jointless"`` as one compiled,
        GIL-free call (:func:`cmd_env.mujoco._fast.advance_jointless`: the same MuJoCo functions
        and kernels in the same order). A step whose contacts the views do not cover is
        finished here (after its position stage) and the loop resumed. ``finish``:
        :meth:`finish_period` after the last step, in the compiled call when that call completes
        the period and the finish's contacts are covered; returns whether it did (else the
        caller runs it). ``rows``: ``(i, P, V, D, E)``: then also :meth:`read_rows` of the
        finished period in the same call (:func:`cmd_env.mujoco._fast.read_products`: the same
        MuJoCo and BLAS functions as ``read_rows``; done when this returns True). ``first``: the
        result of a first kernel call already made (:meth:`period`), continued from here."""
        m, d = self.model, self.data
        kern, integrate = _fast.advance_jointless_packed, self._integrate
        pack = self._jl_pack
        if pack is None:
            pack = self._jointless_pack()
        ro, rows = (False, self._no_rows) if rows is None else (True, rows)
        left = n_substeps
        while left:
            if first is None:
                k = kern(pack, left, *self._kernel_views(), finish, ro, *rows)
            else:
                k, first = first, None
            if k >= 0:
                return finish
            if -k > left:  # (the finish's contacts: finish_period runs in Python)
                return False
            self._check_contacts()  # (rebinds: the step's contacts are there)
            self._select_contacts(False)
            mujoco.mj_sensorPos(m, d)
            _fast.pre_step(d.ncon, self._cgeom, self._cpos, *self._args)
            self._jointless_drag(self._torque_rf)
            mujoco.mj_forwardSkip(m, d, _STAGE_POS, 0)
            mujoco.mj_checkAcc(m, d)
            integrate(m, d)
            left -= -k
        return False  # (the last step was finished here: finish_period is the caller's)

    def _advance_one_contact(self, n_substeps: int) -> None:
        """:meth:`advance` with ``wheel_contacts="deepest"``: every physics step is ``mj_step``
        split after the position stage, where :meth:`_select_contacts` keeps one contact per
        wheel; the per-step work (:meth:`pre_step`) runs before the step on the last step's
        contacts (``roller_contacts="previous"``) or after the selection on the current ones."""
        m, d = self.model, self.data
        self._check_contacts()
        kern, args, skip, integrate = _fast.pre_step, self._args, _STAGE_POS, self._integrate
        pre, current, select = self._flags, self._current, self._select_contacts
        centred, jointless = self._centred, self._jointless
        for _ in range(n_substeps):
            if pre and not current:
                n = d.ncon
                if n and self._cview is None:
                    self._check_contacts()
                kern(n, self._cgeom, self._cpos, *args)
            mujoco.mj_checkPos(m, d)
            mujoco.mj_checkVel(m, d)
            mujoco.mj_fwdPosition(m, d)
            select(False)
            mujoco.mj_sensorPos(m, d)
            if pre and current:
                kern(d.ncon, self._cgeom, self._cpos, *args)
            if centred:
                self._roller_drag(pre and current and self._torque_rf)
            elif jointless:
                self._jointless_drag(self._torque_rf)
            mujoco.mj_forwardSkip(m, d, skip, 0)
            mujoco.mj_checkAcc(m, d)
            integrate(m, d)

    def _select_contacts(self, check: bool = True) -> None:
        """``wheel_contacts="deepest"``: after the collision stage, keep one roller contact per
        wheel -- the deepest -- and rebuild the constraints from the remaining contacts
        (``mj_makeConstraint``, ``mj_island``, ``mj_projectConstraint``: what ``mj_fwdPosition``
        runs after ``mj_collision``; the transmission does not depend on contacts). Nothing is
        rebuilt on the (most) steps where no wheel has two contacts. ``check=False``: the
        contact views' address was checked at the start of the control period (``advance``)."""
        d = self.data
        n = d.ncon
        if self._centred:
            self._centre_contacts(check)
            return
        if self._jointless:
            self._jointless_contacts(check)
            return
        if n < 2 and not (n and self._truncate):
            return
        if self._cview is None or (check and _fast.contact_address(d) != self._cview):
            self._check_contacts()
        k = n
        if self._truncate:
            k = self._truncate_contacts(n)
        if k >= 2:
            k = _fast.one_contact_per_wheel(k, self._cgeom, self._cdist, self._craw, self._cstride,
                                            self._geom_roller, self.index.n_rollers, self._best)
        if k != n:
            m = self.model
            d.ncon = k
            mujoco.mj_makeConstraint(m, d)
            if self._island:
                mujoco.mj_island(m, d)
            mujoco.mj_projectConstraint(m, d)

    def _truncate_contacts(self, n: int) -> int:
        """``roller_truncation``: drop the roller contacts beyond a truncated roller's end
        (:func:`cmd_env.mujoco._fast.truncate_roller_contacts`) from the first ``n``; returns
        the new count (the caller sets ``data.ncon`` and rebuilds the constraints)."""
        d = self.data
        return _fast.truncate_roller_contacts(n, self._cgeom, self._cpos, self._craw, self._cstride,
                                              self._geom_roller, self.index.n_rollers, d.geom_xpos,
                                              d.geom_xmat, self._s_max)

    def _centre_contacts(self, check: bool = True) -> None:
        """``wheel_contacts="centred"``: after the collision stage, turn each tread contact's
        frame (first tangent along the wheel's roller axis, friction ``mu``; second along the
        roller's rolling direction, friction :data:`~cmd_env.mujoco.builder.MU_FREE`,
        :func:`cmd_env.mujoco._fast.centre_contacts`) and rebuild the constraints from them
        (``mj_makeConstraint``, ``mj_island``, ``mj_projectConstraint``)."""
        d = self.data
        if not d.ncon:
            self._cw[:] = -1
            return
        if self._cview is None or (check and _fast.contact_address(d) != self._cview):
            self._check_contacts()
        fv = self._frame_views()
        _fast.centre_contacts(d.ncon, self._cgeom, fv[1], fv[2], self._geom_wheel,
                              d.xmat[self.index.pendulum_body], self._roller_axis, MU_FREE, self._cw)
        m = self.model
        mujoco.mj_makeConstraint(m, d)
        if self._island:
            mujoco.mj_island(m, d)
        mujoco.mj_projectConstraint(m, d)

    def _jointless_contacts(self, check: bool = True) -> None:
        """``rollers="jointless"``: after the collision stage (with ``wheel_contacts="deepest"``
        first the selection of one contact per wheel), turn every roller contact's frame --
        first tangent the roller axis projected on the contact plane (friction ``mu``), second
        the rolling direction (friction :data:`~cmd_env.mujoco.builder.MU_FREE`),
        :func:`cmd_env.mujoco._fast.roller_contact_frames` -- and rebuild the constraints."""
        d = self.data
        n = d.ncon
        if not n:
            return
        # (the contact pointer through the compiled view when there is one: data.contact's
        # Python view costs ~40 us)
        if self._cview is None or (check and (int(self._cptr_ref[0]) if self._compiled
                                              else _fast.contact_address(d)) != self._cview):
            self._check_contacts()
        if self._truncate:
            d.ncon = n = self._truncate_contacts(n)
        if self._deepest and n >= 2:
            d.ncon = n = _fast.one_contact_per_wheel(n, self._cgeom, self._cdist, self._craw,
                                                     self._cstride, self._geom_roller,
                                                     self.index.n_rollers, self._best)
        fv = self._frame_views()
        _fast.roller_contact_frames(n, self._cgeom, fv[1], fv[2], self._geom_roller,
                                    d.geom_xmat, MU_FREE)
        m = self.model
        mujoco.mj_makeConstraint(m, d)
        if self._island:
            mujoco.mj_island(m, d)
        mujoco.mj_projectConstraint(m, d)

    def _jointless_drag(self, add: bool) -> None:
        """``rollers="jointless"``: the roller drag at every roller contact
        (:func:`cmd_env.mujoco._fast.jointless_roller_drag`), from the velocities at the current
        ``qvel`` (``mj_comVel``). ``add``: this step's rolling-friction torque is already in
        ``xfrc_applied``."""
        m, d = self.model, self.data
        mujoco.mj_comVel(m, d)
        fv = self._fview[1] if (self._fview is not None and d.ncon) else np.zeros((1, 9))
        _fast.jointless_roller_drag(d.ncon, self._cgeom, self._cpos, fv, self._geom_roller,
                                    self.index.n_rollers, d.cvel, d.subtree_com, m.body_rootid,
                                    self._wheel_bodies, d.xipos, self._kvr_c, d.xfrc_applied, add,
                                    self.roller_drag_power)

    def _roller_drag(self, add: bool) -> None:
        """``wheel_contacts="centred"``: the roller drag force on each wheel at its contact
        (:func:`cmd_env.mujoco._fast.roller_drag`), from the velocities at the current ``qvel``
        (``mj_comVel``). ``add``: this step's rolling-friction torque is already in
        ``xfrc_applied`` (add the drag's moment to it)."""
        m, d = self.model, self.data
        mujoco.mj_comVel(m, d)
        fv = self._fview[1] if self._fview is not None else np.zeros((1, 9))
        _fast.roller_drag(self._cw, self._cpos, fv, d.cvel, d.subtree_com, m.body_rootid,
                          self._wheel_bodies, d.xipos, self._kvr_c, d.xfrc_applied, add)

    def _plain_step(self) -> None:
        """One physics step without the per-step work: ``mj_step``, with the contact selection
        of ``wheel_contacts="deepest"`` (the same split as :meth:`_advance_one_contact`)."""
        m, d = self.model, self.data
        self._ru[0][0] = 0
        if not self._one:
            mujoco.mj_step(m, d)
            return
        mujoco.mj_checkPos(m, d)
        mujoco.mj_checkVel(m, d)
        self.forward()  # (mj_fwdPosition, the selection, mj_sensorPos, mj_forwardSkip)
        mujoco.mj_checkAcc(m, d)
        self._integrate(m, d)

    def forward(self) -> None:
        """``mj_forward`` of this model: with ``wheel_contacts="deepest"`` split after the
        position stage for :meth:`_select_contacts` (``mj_fwdPosition``, selection,
        ``mj_sensorPos``, ``mj_forwardSkip(mjSTAGE_POS)``), so that the contact forces and
        accelerations it leaves are those of the model that :meth:`advance` steps."""
        m, d = self.model, self.data
        self._ru[0][0] = 0  # (the compiled period's saved finish is no longer the data's)
        if not self._one:
            mujoco.mj_forward(m, d)
            return
        mujoco.mj_fwdPosition(m, d)
        self._select_contacts()
        mujoco.mj_sensorPos(m, d)
        if self._centred:
            if self._torque_rf:
                self._apply_rolling_friction()
            self._roller_drag(self._torque_rf)
        elif self._jointless:
            if self._torque_rf:
                self._apply_rolling_friction()
            self._jointless_drag(self._torque_rf)
        mujoco.mj_forwardSkip(m, d, _STAGE_POS, 0)

    def finish_period(self) -> None:
        """Accelerations and contact forces at the end of a control period: ``mj_forward`` at
        the final state under the period's torques (with the rolling-friction torque of that
        state). ``mj_step`` leaves those of the start of its last physics step; this integrates
        nothing and leaves ``qacc_warmstart`` alone. It does refresh the contacts that the next
        :meth:`pre_step` reads, which is why the envs (that call it every period) and a bare
        :meth:`step` loop differ after the first period (both deterministic).

        With ``wheel_contacts="centred"`` or ``rollers="jointless"``, :meth:`forward` applies
        the rolling-friction torque itself (after the position stage, which reads no applied
        force; :func:`cmd_env.mujoco._fast.pre_step` sets ``xfrc_applied[wheel, 3:6]``, it does
        not add), so it is not applied before it too (the same data bit for bit: tested)."""
        if self._torque_rf and not (self._centred or self._jointless):
            self._apply_rolling_friction()
        self.forward()

    def body_acceleration(self, state=None) -> np.ndarray:
        """``(v_x_dot, v_y_dot, phi_ddot, theta_p_ddot)`` (4,) from MuJoCo's ``qacc`` of the
        free joint (after :meth:`finish_period`: at the end of the period), in the body frame:
        with ``(x_ddot, y_ddot)`` the world linear acceleration of B, ``alpha`` the angular
        acceleration (local frame; world ``R alpha``), ``c, s = cos, sin phi``:
        ``v_x_dot = c x_ddot + s y_ddot + phi_dot v_y``, ``v_y_dot = -s x_ddot + c y_ddot -
        phi_dot v_x``, ``phi_ddot = (R alpha)_z``, ``theta_p_ddot = alpha_x`` (about the axle).
        Exact for zero roll, like :func:`cmd_env.mujoco.bridge.qpos_qvel_to_state`.
        ``state``: ``get_state()`` of the current data if the caller has it (not recomputed)."""
        d = self.data
        r = self.index.root_dof
        R = d.xmat[self.index.pendulum_body].reshape(3, 3)
        p, v = self.get_state() if state is None else state
        xdd, ydd = float(d.qacc[r]), float(d.qacc[r + 1])
        alpha = np.asarray(d.qacc[r + 3:r + 6], dtype=float)
        wd = R @ alpha
        return np.array(body_frame_acceleration(p[2], v[0], v[1], v[2], xdd, ydd, wd[2], alpha[0]))

    def read_rows(self, i: int, P, V, D, E) -> None:
        """Row ``i`` of ``P``, ``V`` (:meth:`get_state`), ``D`` (:meth:`body_acceleration`) and
        ``E`` (``(|roll()|, min wheel_normal_forces())``) from the current data -- the same values
        bit for bit (tested): what the batched backend reads at the end of every control period.
        The arithmetic is that of :func:`~cmd_env.mujoco.bridge.qpos_qvel_to_state`
        (:func:`~cmd_env.mujoco.bridge.yaw_pitch_roll_from_mat`,
        :func:`~cmd_env.model.kinematics.inertial_to_body`) and
        :func:`~cmd_env.mujoco.bridge.body_frame_acceleration`, compiled from those functions;
        the three matrix products are numpy's (``R @ w``: its BLAS rounding) -- computed by
        numpy here, or, in :meth:`period`'s compiled call, by the same BLAS functions numpy's
        ``matmul`` calls (:func:`cmd_env.mujoco._fast.read_products`, checked against numpy at
        load). Leaves the root orientation matrix in ``_rows_views[0]``."""
        R9, R, axle, quat, q_xy, qv_ang, Rx, qa_ang = self._rows_views
        mujoco.mju_quat2Mat(R9, quat)
        w = R @ qv_ang
        _read_rows(R, self._root_qvel, self._root_qacc, q_xy, w, float(w @ axle), Rx @ qa_ang,
                   self.wheel_normal_forces(), i, P, V, D, E)

    def period(self, tau, n_substeps: int, i: int, P, V, D, E) -> bool:
        """One control period of the envs at torques ``tau`` (n_w,) -- ``data.ctrl``,
        :meth:`advance` ``(n_substeps, finish=True)``, then :meth:`read_rows` ``(i, P, V, D,
        E)`` -- with the heading update sharing the read-out's orientation matrix (the same
        ``mju_quat2Mat`` of the same quaternion: the same heading). Returns whether MuJoCo
        flagged a blow-up in the period (:meth:`warning_count` rose). What the batched backend's
        threads run per env: the same data and rows bit for bit as those calls (tested), with
        fewer Python calls while holding the GIL. No checks (:meth:`step` checks; the batch
        checks its torques)."""
        if _PERIOD not in _SEEN:
            with _notice(_PERIOD):
                return self.period(tau, n_substeps, i, P, V, D, E)
        if self._period_packed:  # (ctrl, the warning counts, the period and its read-out: one call)
            pack = self._jl_pack
            if pack is None:
                pack = self._jointless_pack()
            k = self._pp(pack, tau, n_substeps, *self._kernel_views(), i, P, V, D, E)
            return self._period_rest(k, n_substeps, i, P, V, D, E)
        self._ctrl[self._act] = tau
        before = self.warning_count()
        if self._jointless and self._compiled and self._current:
            ro = self._read_compiled
            done = self._advance_jointless_compiled(n_substeps, True, (i, P, V, D, E) if ro else None)
            if not done:  # (advance's order: heading, then finish_period)
                self._track_heading()
                self.finish_period()
            if not (done and ro):  # (else the compiled call read the rows)
                self.read_rows(i, P, V, D, E)
            if done:  # (the heading from the read-out's orientation matrix)
                self._heading_from(self._rows_views[0])
        else:
            self.advance(n_substeps, finish=True)
            self.read_rows(i, P, V, D, E)
        return self.warning_count() > before

    def _period_rest(self, k: int, n_substeps: int, i: int, P, V, D, E) -> bool:
        """:meth:`period` after its compiled call returned ``k`` (``_fast.period_packed``, or
        ``MujocoBatch``'s ``_fast.period_chunk`` for this env): nothing more (``k >= 0``: that call
        updated the heading too), or -- ``k < 0``, a step whose contacts the views did not cover --
        the rest of the period in Python. Returns whether MuJoCo flagged a blow-up in the period."""
        if k >= 0:  # (the compiled call updated the heading: _fast.period_packed)
            return bool(self._wout[1] > self._wout[0])
        before = int(self._wout[0])
        if self._advance_jointless_compiled(n_substeps, True, (i, P, V, D, E), first=k):
            self._heading_from(self._rows_views[0])
        else:  # (advance's order: heading, then finish_period)
            self._track_heading()
            self.finish_period()
            self.read_rows(i, P, V, D, E)
        return self.warning_count() > before

    def _drop_ci(self) -> None:
        """Forget :meth:`_chunk_item`'s cached item (the pack or the contact binding changed)
        and tell the batch that holds this model, if any, to ask for it again."""
        self._ci = None
        if self._batch_dirty is not None:
            self._batch_dirty[0] = True

    def _chunk_item(self):
        """``(pack, *contact views)``: :meth:`period`'s compiled-call arguments but the torques,
        the step count and the rows (``MujocoBatch``'s ``_fast.period_chunk``), the same tuple
        object while neither the pack nor the contact binding changes (``_ci``, cleared where
        either changes: ``MujocoBatch`` calls this only when it is). Only where
        ``_period_packed``."""
        pack = self._jl_pack
        if pack is None:
            pack = self._jointless_pack()
        views = self._kernel_views()
        ci = self._ci
        if ci is None or ci[0] is not pack or ci[1] is not views:
            ci = self._ci = (pack, views, (pack, *views))
        return ci[2]

    def warning_count(self) -> int:
        """How many times MuJoCo has flagged a numerical blow-up (bad qpos/qvel/qacc: it then
        resets the data) since the last reset; compare before and after a step."""
        if self._compiled:  # (the same counters, through a view: no Python wrappers)
            w = self._warn_ref
            return int(w[_BAD_WARNINGS[0]]) + int(w[_BAD_WARNINGS[1]]) + int(w[_BAD_WARNINGS[2]])
        w = self.data.warning
        return sum(int(w[k].number) for k in _BAD_WARNINGS)

    def pre_step(self) -> None:
        """What :meth:`step` does before every ``mj_step``: rolling friction
        (``rolling_friction="torque"``) and the massless-roller emulation
        (``roller_spin="massless"``, see :meth:`_massless_rollers`), in one compiled call
        (:func:`cmd_env.mujoco._fast.pre_step`)."""
        if self._flags:
            self._check_contacts()
            _fast.pre_step(self.data.ncon, self._cgeom, self._cpos, *self._args)

    def _massless_rollers(self) -> None:
        """Emulate the analytic model's massless rollers (``roller_spin="massless"``).

        A roller not in the current contact list gets no hinge damping and the eq (7) spin
        rate ``v_x / (b sin alpha_i)`` of its wheel (``v_x`` of B along the axle), so that it
        meets the floor already spinning with it; rollers in contact keep the ``k_vr``
        damping (implicit in MuJoCo's Euler step) at the roller's own contact radius: the
        contact sits ``rho < b`` from the roller axis off the barrel centre, so the roller
        spins ``v / rho``; damping ``k_vr (rho/b)^2`` gives the analytic force ``k_vr v / b^2``
        and power ``k_vr (v/b)^2`` (eq (7)'s roller). Without this, a roller leaves contact,
        stops within ``I / k_vr ~ 0.3 ms`` and must be spun up from rest by friction at every
        roller transition -- with the implicit damping its effective inertia in a step is
        ``I + dt k_vr`` (8x ``I`` at 2 ms), and the spin-up slip and impulses are what made
        the robot slip, yaw and fall when moving along the axle (docs/mujoco.md). The
        momentum this adds is that of the free rollers, ``I Omega`` (~1e-5 N m s each).
        Contacts, roller poses and the axle are those of the last ``mj_step``'s (or
        ``mj_forward``'s) position stage; ``v_x`` is from the current ``qvel``.
        """
        if self._massless:
            self._check_contacts()
            _fast.pre_step(self.data.ncon, self._cgeom, self._cpos,
                           *self._args[:-4], self._ints_massless, *self._args[-3:])

    def _apply_rolling_friction(self) -> None:
        """Ground torque ``-k_rw theta_i_dot`` about the axle on each wheel (theta_i abs. rate),
        as a body torque in ``xfrc_applied`` (compiled, :func:`cmd_env.mujoco._fast.pre_step`)."""
        _fast.pre_step(0, self._cgeom, self._cpos, *self._args[:-4], self._ints_rf, *self._args[-3:])

    # ------------------------------------------------------------------ compiled pre-step buffers
    def _bind_buffers(self) -> None:
        """Views of the model/data buffers that :func:`cmd_env.mujoco._fast.pre_step` works on
        (taken once: MuJoCo never reallocates them for a given ``MjModel``/``MjData``)."""
        m, d, idx = self.model, self.data, self.index
        flags = (_fast.ROLLING_FRICTION if self._torque_rf else 0) | (_fast.MASSLESS if self._massless else 0)
        self._flags = flags
        ints = np.array([idx.root_dof, idx.pendulum_body, flags], dtype=np.int64)
        self._ints_massless = ints.copy()
        self._ints_massless[_fast.I_FLAGS] = _fast.MASSLESS
        self._ints_rf = ints.copy()
        self._ints_rf[_fast.I_FLAGS] = _fast.ROLLING_FRICTION
        floats = np.array([self.params.k_vr, self.params.k_rw], dtype=float)
        r, dof = idx.root_qpos, idx.root_dof
        self._quat = d.qpos[r + 3 : r + 7]  # (the root quaternion)
        self._R9 = np.zeros(9)
        self._args = (d.xpos, d.xmat, d.qvel, m.dof_damping, d.xfrc_applied, self._geom_roller,
                      self._roller_body.astype(np.int64), self._roller_dofs.astype(np.int64),
                      self._spin_per_vx, self._inv_b2, idx.wheel_dof.astype(np.int64),
                      idx.wheel_bodies.astype(np.int64), ints, floats, self._free, self._damp)
        # placeholders of the contact views' type while there is no contact (never read)
        self._cgeom = np.lib.stride_tricks.as_strided(np.zeros(2, np.int32), (1, 2), (8, 4))
        self._cpos = np.lib.stride_tricks.as_strided(np.zeros(3), (1, 3), (24, 8))
        self._cview = None
        self._fview = None  # (wheel_contacts="centred": the contact frame/friction views)
        self._kv = None  # (_kernel_views' cache, keyed by the contact binding)
        self._drop_ci()  # (_chunk_item's cache: cleared wherever the binding or the pack changes)
        if self._jointless:  # placeholders of the views' types while there is no contact
            self._jl_frame_ph = (np.lib.stride_tricks.as_strided(np.zeros(18), (1, 9), (144, 8)),
                                 np.lib.stride_tricks.as_strided(np.zeros(10), (1, 5), (80, 8)))
            self._jl_rec_ph = (np.lib.stride_tricks.as_strided(np.zeros(2), (1,), (16,)),
                               np.zeros(8, dtype=np.uint8), 8)
        # the compiled period loop (MujocoOptions.compiled_period; _fast.advance_current)
        self._compiled = self.options.compiled_period and _fast.c_api() is None
        if self._jointless:  # (advance_jointless's arguments that no contact rebinding changes:
            # views taken once, as MjData's properties make a new view per access)
            self._jl_args = (d.geom_xmat, MU_FREE, idx.n_rollers, self._best, self._truncate, self._s_max,
                             d.geom_xpos, d.cvel, d.subtree_com, m.body_rootid, d.xipos, self._kvr_c,
                             self.roller_drag_power, self._torque_rf)
        if self._compiled:
            self._m_addr, self._d_addr = m._address, d._address
            # the C functions' addresses, this model's own copy: an array shared by the batch's
            # threads would have its reference count (changed atomically by every compiled call
            # that passes it on) bounce between their cores
            self._fn = _fast.FN.copy()
            self._ncon_ref, self._cptr_ref = _fast.data_scalars(d)
            self._warn_ref = _fast.warning_numbers(d)
            self._f6 = np.zeros(6)
            self._icode = _fast.INTEGRATOR_CODE[self.options.integrator]
            if self._jointless:  # (the roller--floor pair filter of the compiled period)
                from cmd_env.mujoco.pair_filter import build_tables

                self._pf, self.pair_filter_off = build_tables(m, d, idx, self.options, self.options.pair_filter)
                self._sp = _fast.split_args(m, d) if _fast.SPLIT_POSITION else (0, np.zeros(1, dtype=np.uint8))
                self._jl_pack = None
                self._drop_ci()
        # the read-out (read_rows): views of the buffers it reads (MuJoCo never reallocates them)
        R9 = np.zeros(9)
        R = R9.reshape(3, 3)
        self._rows_views = (R9, R, R[:, 0], self._quat, d.qpos[r : r + 2], d.qvel[dof + 3 : dof + 6],
                            d.xmat[idx.pendulum_body].reshape(3, 3), d.qacc[dof + 3 : dof + 6])
        self._root_qvel, self._root_qacc = d.qvel[dof : dof + 6], d.qacc[dof : dof + 6]
        self._ctrl, self._act = d.ctrl, idx.actuators  # (period: MjData's properties make a view per access)
        # the compiled read-out (period; _fast.read_products: numpy's own BLAS for the products)
        self._read_compiled = self._compiled and self._jointless and _fast.BLAS is not None
        # period() as one compiled call (_fast.period_packed) where the compiled period reads
        # the rows itself (jointless, compiled, current contacts, numpy's BLAS found)
        self._period_packed = self._read_compiled and self._current
        self._pp = _fast.period_packed if self._period_packed else None
        self._wout = np.zeros(2, dtype=np.int64)  # (period_packed's warning counts before / after)
        # (advance_jointless's reuse of its last finish's position stage: ok flag, qpos, the first
        # contact frame, ncon; cleared by forward() and _plain_step, which every other writer of
        # the data here goes through, and checked against the data before each reuse)
        self._ru = (np.zeros(1, dtype=np.int64), np.zeros(m.nq), np.zeros(9), np.zeros(1, dtype=np.int64))
        if self._compiled and self._jointless:  # (advance_jointless's read-out arguments)
            self._ro_args = (d.qpos, d.qacc, self._geom_read, self._f6, np.zeros(self.params.n_w), R9,
                             np.zeros(3), np.zeros(3), np.array([r, dof, idx.pendulum_body], dtype=np.int64))
            self._no_rows = (0, *(np.zeros((1, k)) for k in (4, 4, 4, 2)))  # (unused placeholders)

    def _check_contacts(self) -> None:
        """(Re)bind the contact views if there are contacts and they are unbound or moved."""
        d = self.data
        if not d.ncon:
            return
        if self._cview is not None and _fast.contact_address(d) == self._cview:
            return
        v = _fast.contact_views(d)
        self._cview, self._cgeom, self._cpos = v
        self._drop_ci()
        if self._one:
            _, self._craw, self._cstride, self._cdist = _fast.contact_records(d)

    def applied_torque(self) -> np.ndarray:
        """The wheel torques actually applied in the last physics step [N m], (n_w,).

        MuJoCo's ``actuator_force``: the commanded ``tau`` clipped by the motors' ``ctrlrange``
        ``[-tau_max, tau_max]`` (gear 1, so this is also the generalised force on each wheel
        hinge, ``+tau_i`` on the wheel and ``-tau_i`` on the body). Report this, not the command,
        as the torque the robot used (:attr:`last_clipped` says whether they differ).
        """
        return np.array(self.data.actuator_force[self.index.actuators])

    # ------------------------------------------------------------------ what the analytic state drops
    def roll(self) -> float:
        """Current roll [rad]: tilt of the axle out of the floor plane (from ``qpos``, no lag).

        Positive when the ``+b_x`` end of the axle is higher. ``get_state()`` drops it (the
        analytic model has none); a robot whose CoM lies outside its wheels tips over here.
        """
        return roll_from_qpos(self.built, self.data.qpos)

    def tipped(self, threshold: float = 0.2) -> bool:
        """Whether ``|roll()| > threshold`` [rad]: the robot has fallen over sideways.

        A termination test for the envs: ``get_state()`` cannot show it (no roll in the
        analytic state). ``threshold`` must be finite and in ``(0, pi/2]``.
        """
        if isinstance(threshold, (bool, np.bool_)) or not isinstance(threshold, (int, float, np.floating, np.integer)) \
                or not np.isfinite(threshold) or not 0 < threshold <= np.pi / 2:
            raise ParameterError("threshold", threshold, "a roll angle 0 < threshold <= pi/2 rad")
        return bool(abs(self.roll()) > threshold)

    def wheel_normal_forces(self) -> np.ndarray:
        """Normal force of the floor on each wheel [N] (n_w,), summed over its roller contacts.

        From the contacts of the last physics step (``mj_contactForce``; after
        :meth:`set_state` those of ``mj_forward``). ``0`` for a wheel that has lifted off --
        the analytic model assumes every wheel on the floor; the envs report the minimum as
        the lift-off constraint. At rest the forces sum to the whole robot's weight
        ``(m_p + n_w m_w) g`` (tested).
        """
        d, m = self.data, self.model
        out = np.zeros(self.n_w)
        n = d.ncon
        if n and self._compiled and self._cview is not None and int(self._cptr_ref[0]) == self._cview:
            # compiled (_fast.wheel_normal_forces): the same contacts, forces and sums
            _fast.wheel_normal_forces(self._fn, self._m_addr, self._d_addr, n, self._cgeom, self._geom_read,
                                      self.index.n_rollers, out, self._f6)
        elif n:
            r = self._geom_read[d.contact.geom[:n]].max(axis=1)
            f6 = np.zeros(6)
            nr = self.index.n_rollers
            for c in np.nonzero(r >= 0)[0]:
                mujoco.mj_contactForce(m, d, int(c), f6)
                out[r[c] // nr] += f6[0]
        return out

    def diagnostics(self) -> dict:
        """What the MuJoCo state has beyond the analytic ``(p, v)`` (current ``qpos``/``data``).

        ``roll`` [rad] (see :meth:`roll`), ``axle_height`` [m] (ground truth, of B),
        ``heave`` [m] (``axle_height - r_w``; ~ the contact penetration at rest),
        ``n_contacts``, ``applied_torque`` (n_w,) [N m], ``clipped`` (last ``step``) and
        ``wheel_normal_forces`` (n_w,) [N] (:meth:`wheel_normal_forces`).
        """
        r = self.index.root_qpos
        z = float(self.data.qpos[r + 2])
        return {"roll": self.roll(), "axle_height": z, "heave": z - self.params.r_w,
                "n_contacts": int(self.data.ncon), "applied_torque": self.applied_torque(),
                "clipped": self.last_clipped, "wheel_normal_forces": self.wheel_normal_forces()}

    # ------------------------------------------------------------------ rendering
    def render_frame(self, renderer, camera: str | int = "side") -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of the current state from ``camera``."""
        renderer.update_scene(self.data, camera=camera)
        return renderer.render()

    def to_xml(self) -> str:
        return self.built.to_xml()
