"""``MujocoCMD``: the roller model of a CMD as a steppable simulator with the analytic state API.

Torque limits: ``step(tau)`` writes ``tau`` into ``data.ctrl``; the motors have
``ctrlrange = [-tau_max, tau_max]`` with ``ctrllimited``, so MuJoCo clips every torque to
``+-tau_max``: what reaches the wheel is :meth:`MujocoCMD.applied_torque` (the torque
actually applied -- report that one). The clipping is the
actuator's, documented, not silent: :attr:`MujocoCMD.last_clipped` says whether it happened.
Non-finite torques raise :class:`StateShapeError`.
"""

from __future__ import annotations

import numpy as np

import mujoco

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model.params import CMDParams
from cmd_env.model.validation import check_last_dim
from cmd_env.mujoco.bridge import (qpos_qvel_to_state, roll_from_qpos, set_analytic_pose,
                                   state_to_qpos_qvel)
from cmd_env.mujoco.builder import BuiltModel, MujocoOptions, build, roller_geometries
from cmd_env.mujoco.sensors import CMDSensors

__all__ = ["MujocoCMD", "set_analytic_pose"]


class MujocoCMD:
    """MuJoCo roller model of the CMD described by ``params``.

    Args:
        params: the physical parameters (same object the analytic model uses).
        n_rollers: passive rollers per wheel (>= 3; default 12).
        timestep: physics step [s] (default :class:`MujocoOptions`' 2 ms).
        **options: any other :class:`MujocoOptions` field (contact settings etc.).
    """

    def __init__(self, params: CMDParams, n_rollers: int = 12, timestep: float | None = None, **options):
        self.options = MujocoOptions.from_kwargs(timestep=timestep, **options)
        self.built: BuiltModel = build(params, n_rollers, self.options)
        self.params = params
        self.model: mujoco.MjModel = self.built.model
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self.index = self.built.index
        self.geometries = roller_geometries(self.built)
        self.sensors = CMDSensors(self.built, self.data)
        self.last_clipped = False
        self._torque_rf = self.options.rolling_friction == "torque" and params.k_rw > 0
        self.z_offset = 0.0
        self.z_offset = self._static_penetration()
        self.reset()

    # ------------------------------------------------------------------ properties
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
            mujoco.mj_step(self.model, self.data)
        z = self.sensors.base_height()
        self.data.xfrc_applied[:] = 0
        return float(z - env)

    def set_state(self, p, v) -> None:
        """Analytic ``(p, v)`` -> qpos/qvel (wheels/rollers consistent with no slip), mj_forward."""
        state_to_qpos_qvel(self.built, self.data.qpos, self.data.qvel, p, v, self.geometries,
                           self.z_offset)
        self.data.qacc_warmstart[:] = 0
        mujoco.mj_forward(self.model, self.data)

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p (4,), v (4,))`` in analytic coordinates."""
        return qpos_qvel_to_state(self.built, self.data.qpos, self.data.qvel)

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
        for _ in range(int(n_substeps)):
            if self._torque_rf:
                self._apply_rolling_friction()
            mujoco.mj_step(self.model, self.data)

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

    def diagnostics(self) -> dict:
        """What the MuJoCo state has beyond the analytic ``(p, v)`` (current ``qpos``/``data``).

        ``roll`` [rad] (see :meth:`roll`), ``axle_height`` [m] (ground truth, of B),
        ``heave`` [m] (``axle_height - r_w``; ~ the contact penetration at rest),
        ``n_contacts``, ``applied_torque`` (n_w,) [N m] and ``clipped`` (last ``step``).
        """
        r = self.index.root_qpos
        z = float(self.data.qpos[r + 2])
        return {"roll": self.roll(), "axle_height": z, "heave": z - self.params.r_w,
                "n_contacts": int(self.data.ncon), "applied_torque": self.applied_torque(),
                "clipped": self.last_clipped}

    def _apply_rolling_friction(self) -> None:
        """Ground torque ``-k_rw theta_i_dot`` about the axle on each wheel (theta_i abs. rate)."""
        d, idx = self.data, self.index
        # absolute wheel rate about the axle: hinge rate + pendulum rate about its x axis
        thd = d.qvel[idx.wheel_dof] + d.qvel[idx.root_dof + 3]
        axle = d.xmat[idx.pendulum_body].reshape(3, 3)[:, 0]
        tq = -self.params.k_rw * thd
        d.xfrc_applied[idx.wheel_bodies, 3:6] = tq[:, None] * axle[None, :]

    # ------------------------------------------------------------------ rendering
    def render_frame(self, renderer, camera: str | int = "side") -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of the current state from ``camera``."""
        renderer.update_scene(self.data, camera=camera)
        return renderer.render()

    def to_xml(self) -> str:
        return self.built.to_xml()
