"""Physics backends behind the tasks: the analytic model (batched) and MuJoCo (single).

A backend owns the state ``(p, v)`` of ``n_envs`` robots and advances it by one control period
under wheel torques held constant (zero-order hold). Tasks never see which backend runs: they
read ``p``, ``v`` and write torques, so switching backend changes nothing else.

* :class:`AnalyticBackend`: :func:`cmd_env.model._fast.rk4_tau` -- ``u = Lambda tau`` and
  ``substeps`` RK4 steps of the generated model per control period, all envs in one compiled
  call on an ``(N, 8)`` state array (``N = 1`` is the same call). Per-env parameters
  (randomisation) are rows of per-env ``Lambda`` and lumped constants, updated at reset.
* MuJoCo: :func:`make_backend` returns :class:`cmd_env.mujoco.batch.MujocoBatch` for every
  ``n_envs >= 1`` (one :class:`cmd_env.mujoco.sim.MujocoCMD` per env, ``round(dt / timestep)``
  MuJoCo steps per control period, the envs stepped in native threads; its compiled
  end-of-period read-out makes the single env ~1.3x faster than :class:`MujocoBackend`).
  :class:`MujocoBackend` (one robot, plain Python read-out) is the single-model reference the
  tests compare ``MujocoBatch(n_envs=1)`` with, bit for bit.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from cmd_env.envs.render import ensure_headless_gl
from cmd_env.errors import MissingDependencyError, ParameterError
from cmd_env.model import CMDParams, CMDParamsBatch, _fast


# Headless by default: MuJoCo picks its GL backend when it is first imported, so choose EGL
# (if neither MUJOCO_GL nor a display is set) before anything here imports mujoco.
ensure_headless_gl()


@runtime_checkable
class Backend(Protocol):
    """What the core (:class:`cmd_env.envs.core.CMDCore`) calls on a physics backend -- all of
    it. A backend with ``fused_step = True`` also exposes its state as one array ``X``
    (n_envs, 8) = ``[p, v]`` that the core replaces, and the RK4 constants (``h``,
    ``substeps``, :meth:`kernel_params`): the fused step then runs its physics inside the one
    compiled call (:mod:`cmd_env.envs._fused`)."""

    n_envs: int
    n_w: int
    supports_batch: bool
    fused_step: bool

    def set_params(self, idx: np.ndarray, params: list[CMDParams]) -> None:
        """Give envs ``idx`` new parameters (called at reset)."""

    def set_state(self, idx: np.ndarray, p: np.ndarray, v: np.ndarray) -> None:
        """Change the state of envs ``idx`` mid-episode (p, v of shape (len(idx), 4)): pushes."""

    def reset_state(self, idx: np.ndarray, p: np.ndarray, v: np.ndarray) -> None:
        """Start envs ``idx`` from (p, v) (a fresh episode)."""

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current ``(p, v)``, shape (n_envs, 4) each (copies)."""

    def params_of(self, i: int) -> CMDParams:
        """The parameters of env ``i`` (after randomisation)."""

    def model_params(self):
        """Parameters as the analytic model takes them for all envs (for the PFL w-mode)."""

    def step(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance every env by one control period with torques ``tau`` (n_envs, n_w)."""

    def state_derivative(self) -> np.ndarray:
        """``v_dot`` (n_envs, 4) at the end of the last step, under its torques (body frame:
        v_x_dot, v_y_dot, phi_ddot, theta_p_ddot): the accelerations the constraints bound."""

    def tipped(self) -> np.ndarray:
        """(n_envs,) bool: rolled over (MuJoCo; the analytic model has no roll: all False)."""

    def extra_constraints(self) -> np.ndarray | None:
        """Backend-only constraint values (n_envs, 2) ``(|roll| [rad], smallest wheel normal
        force [N])`` at the end of the last step, or None (the analytic model has neither)."""

    def step_rows(self, tau: np.ndarray) -> tuple:
        """``(p0, v0, p, v, D, E, tipped)``: :meth:`get_state`, :meth:`step`,
        :meth:`state_derivative`, :meth:`extra_constraints`, :meth:`tipped` -- what the core
        reads around a step that is not fused (:func:`step_rows_by_calls`, or one call of the
        backend's own: ``MujocoBatch``)."""

    def render_pose(self, index: int, width: int, height: int) -> np.ndarray:
        """An RGB frame (height, width, 3) uint8 of env ``index``."""

    def close(self) -> None: ...


def step_rows_by_calls(backend, tau) -> tuple:
    """:meth:`Backend.step_rows` as the five calls it stands for, in order."""
    p0, v0 = backend.get_state()
    p, v = backend.step(tau)
    return p0, v0, p, v, backend.state_derivative(), backend.extra_constraints(), backend.tipped()


class AnalyticBackend:
    """Batched RK4 on the analytic model (``cmd_env.model``): one compiled call per period."""

    supports_batch = True
    fused_step = True

    def __init__(self, params: CMDParams, n_envs: int, dt: float, substeps: int):
        self.base = params
        self.n_envs = int(n_envs)
        self.n_w = params.n_w
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps  # the RK4 step
        self.X = np.zeros((self.n_envs, 8))  # [p, v] per env; replaced (never written) by step
        self._params = [params] * self.n_envs
        self._uniform = True  # all envs share self.base
        self._custom = np.zeros(self.n_envs, dtype=bool)  # env i has parameters != self.base
        self._batch: CMDParamsBatch | None = None
        self._lam = np.broadcast_to(params.Lambda, (self.n_envs, 3, self.n_w)).copy()
        self._K = np.broadcast_to(np.array(params.lumped, dtype=float), (self.n_envs, _fast.N_LUMPED)).copy()
        self._lam1 = params.Lambda[None].copy()  # (writeable, as the per-env rows: one kernel specialisation)
        self._tau = np.zeros((self.n_envs, self.n_w))
        self._K1 = np.array([params.lumped], dtype=float)
        self._renderer = None
        self.render_quality = "fast"

    # -------------------------------------------------------------- parameters
    def set_params(self, idx, params):
        idx = np.asarray(idx, dtype=int)
        for j, i in enumerate(idx):  # reset-time only: rows of the per-env constants
            prm = params[j]
            self._params[i] = prm
            self._custom[i] = not (prm is self.base or prm == self.base)
            self._lam[i] = prm.Lambda
            self._K[i] = prm.lumped
        self._uniform = not self._custom.any()
        self._batch = None  # rebuilt (once) by the next model_params() call (the w mode's PFL)

    def model_params(self):
        if self._uniform:
            return self.base
        if self._batch is None:
            self._batch = CMDParamsBatch(self._params)
        return self._batch

    def params_of(self, i: int) -> CMDParams:
        return self._params[i]

    def tipped(self):
        return np.zeros(self.n_envs, dtype=bool)

    def kernel_params(self):
        """``(LAM, K)`` as :func:`cmd_env.model._fast.rk4_tau` takes them (one row if uniform)."""
        return (self._lam1, self._K1) if self._uniform else (self._lam, self._K)

    # -------------------------------------------------------------- state
    @property
    def p(self):
        return self.X[:, :4]

    @property
    def v(self):
        return self.X[:, 4:]

    def set_state(self, idx, p, v):
        # copy on write: the arrays handed out by get_state/step (info["p"], ...) never change
        X = self.X.copy()
        X[idx, :4] = p
        X[idx, 4:] = v
        self.X = X

    reset_state = set_state

    def get_state(self):
        return self.X[:, :4].copy(), self.X[:, 4:].copy()

    def step(self, tau):
        """One control period (:func:`cmd_env.model._fast.rk4_tau`, ``u = Lambda tau`` inside);
        returns views ``(p, v)`` of a new state array (never written into later)."""
        lam, K = self.kernel_params()
        self._tau = np.array(tau, dtype=float)
        self.X = X = _fast.rk4_tau(self.X, tau, lam, K, self.h, self.substeps)
        return X[:, :4], X[:, 4:]

    def state_derivative(self):
        """The model's ``v_dot`` at the current state under the last step's torques
        (:func:`cmd_env.model._fast.vdot_tau_into`, as the fused step computes it)."""
        lam, K = self.kernel_params()
        D = np.empty((self.n_envs, 4))
        _fast.vdot_tau_into(self.X, self._tau, lam, K, D)
        return D

    def extra_constraints(self):
        return None

    step_rows = step_rows_by_calls  # (the core fuses this backend's step: unused there)

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None  # (a GL context; made again on the next render)
        return d

    # -------------------------------------------------------------- rendering
    def render_pose(self, index, width, height):
        if self._renderer is None:
            from cmd_env.envs.render import PoseRenderer

            self._renderer = PoseRenderer(self._params[index], width, height, self.render_quality)
        return self._renderer.render(self.p[index], self.v[index], self._params[index])

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class MujocoBackend:
    """One robot simulated by MuJoCo (rollers in contact), ``cmd_env.mujoco.sim.MujocoCMD``.

    Not what :func:`make_backend` returns (that is :class:`cmd_env.mujoco.batch.MujocoBatch`,
    also for one env): kept as the plain single-model reference that ``MujocoBatch`` is tested
    against (same trajectory, observations and constraint values, bit for bit)."""

    supports_batch = False
    fused_step = False

    def __init__(self, params: CMDParams, n_envs: int, dt: float, substeps: int, options: dict):
        if n_envs != 1:
            raise ParameterError("n_envs", n_envs, "1 (use cmd_env.mujoco.batch.MujocoBatch for several envs)")
        try:
            from cmd_env.mujoco.sim import MujocoCMD
        except ImportError as e:  # the simulator module or mujoco itself is missing
            raise MissingDependencyError("mujoco", purpose=f"backend='mujoco' ({e})") from e
        self._cls = MujocoCMD
        self.options = dict(options)
        self.n_envs = 1
        self.n_w = params.n_w
        self.dt = float(dt)
        self._substeps_cfg = int(substeps)
        self._params = params
        self._build(params)
        self._renderer = None
        self.render_quality = "fast"

    def _build(self, params):
        self.sim = self._cls(params, **self.options)
        n = self.dt / self.sim.dt
        self.n_sub = max(1, int(round(n)))
        if abs(self.n_sub * self.sim.dt - self.dt) > 1e-9 * max(1.0, self.dt):
            raise ParameterError(
                "dt", self.dt, f"a multiple of the MuJoCo timestep {self.sim.dt} s "
                "(or pass mujoco={'timestep': ...})"
            )
        self._bad = False
        self._wheel_of = {int(g): i for i, row in enumerate(self.sim.index.roller_geoms) for g in row}

    def set_params(self, idx, params):
        if params[0] != self._params:
            self._params = params[0]
            self.close_renderer()
            self._build(params[0])

    def model_params(self):
        return self._params

    def params_of(self, i):
        return self._params

    def reset_state(self, idx, p, v):
        self.sim.reset()
        self.sim.set_state(np.asarray(p, float).reshape(4), np.asarray(v, float).reshape(4))

    def set_state(self, idx, p, v):
        self.sim.set_state(np.asarray(p, float).reshape(4), np.asarray(v, float).reshape(4))

    def get_state(self):
        p, v = self.sim.get_state()
        return np.asarray(p, float).reshape(1, 4).copy(), np.asarray(v, float).reshape(1, 4).copy()

    def _bad_count(self):
        import mujoco

        w = self.sim.data.warning
        return sum(int(w[int(k)].number) for k in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                                                    mujoco.mjtWarning.mjWARN_BADQPOS))

    def step(self, tau):
        before = self._bad_count()
        self.sim.step(np.asarray(tau, float).reshape(self.n_w), self.n_sub)
        # accelerations and contact forces at the end of the period (mj_step leaves those of
        # the start of its last physics step): mj_forward at the final state and torques. It
        # integrates nothing and leaves qacc_warmstart alone, so the trajectory is unchanged.
        # (MujocoCMD.finish_period: with the model's contact selection, as MujocoBatch)
        self.sim.finish_period()
        p, v = self.get_state()
        self._bad = self._bad_count() > before
        if self._bad:
            # MuJoCo reset its data after a numerical blow-up: report it as divergence (NaN
            # state -> the core flags info["diverged"] and keeps the last finite observation)
            p[:] = np.nan
            v[:] = np.nan
        return p, v

    def state_derivative(self):
        """``v_dot`` from MuJoCo's ``qacc`` of the free joint at the end of the step, in the
        body frame: with ``(x_ddot, y_ddot)`` the world linear acceleration of B, ``alpha`` the
        angular acceleration (local frame; world ``R alpha``), ``c, s = cos, sin phi``:
        ``v_x_dot = c x_ddot + s y_ddot + phi_dot v_y``, ``v_y_dot = -s x_ddot + c y_ddot -
        phi_dot v_x``, ``phi_ddot = (R alpha)_z``, ``theta_p_ddot = alpha_x`` (about the axle).
        Exact for zero roll, like :func:`cmd_env.mujoco.bridge.qpos_qvel_to_state`."""
        d = self.sim.data
        idx = self.sim.index
        r = idx.root_dof
        R = d.xmat[idx.pendulum_body].reshape(3, 3)
        p, v = self.get_state()
        phi = p[0, 2]
        c, s = np.cos(phi), np.sin(phi)
        xdd, ydd = float(d.qacc[r]), float(d.qacc[r + 1])
        alpha = np.asarray(d.qacc[r + 3:r + 6], dtype=float)
        wd = R @ alpha
        vx, vy, phid = v[0, 0], v[0, 1], v[0, 2]
        out = np.array([[c * xdd + s * ydd + phid * vy, -s * xdd + c * ydd - phid * vx, wd[2], alpha[0]]])
        if self._bad:
            out[:] = np.nan
        return out

    def extra_constraints(self):
        """``(|roll|, smallest wheel normal force)`` (1, 2) at the end of the step: the roll of
        ``MujocoCMD.roll()``, and per wheel the sum of the normal forces of its rollers'
        contacts (``mujoco.mj_contactForce``, first component: along the contact normal)."""
        import mujoco

        m, d = self.sim.model, self.sim.data
        force = np.zeros(self.n_w)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            w = self._wheel_of.get(int(con.geom1), self._wheel_of.get(int(con.geom2), -1))
            if w >= 0:
                mujoco.mj_contactForce(m, d, i, f6)
                force[w] += f6[0]
        return np.array([[abs(self.sim.roll()), float(force.min())]])

    # -------------------------------------------------------------- pickling
    step_rows = step_rows_by_calls

    def __getstate__(self):
        """Parameters, options and the MuJoCo state (``MjSpec`` and the GL context do not
        pickle: the simulator is built again on unpickling and its data restored)."""
        d = self.__dict__.copy()
        data = self.sim.data
        d["_data"] = {k: np.array(getattr(data, k)) for k in _DATA_FIELDS}
        for k in ("sim", "_cls", "_renderer", "_wheel_of"):
            d.pop(k, None)
        return d

    def __setstate__(self, d):
        from cmd_env.mujoco.sim import MujocoCMD

        data = d.pop("_data")
        self.__dict__.update(d)
        self._cls = MujocoCMD
        self._renderer = None
        self._build(self._params)
        for k, val in data.items():
            if k == "time":
                self.sim.data.time = float(val)
            else:
                getattr(self.sim.data, k)[...] = val
        self.sim.forward()

    def tipped(self):
        """(1,) bool: the robot rolled over about b_y (|roll| > 0.2 rad, ``MujocoCMD.tipped``)."""
        return np.array([self.sim.tipped()])

    def render_pose(self, index, width, height):
        if self._renderer is None:
            from cmd_env.envs.render import set_render_quality
            from cmd_env.mujoco.render import make_renderer

            set_render_quality(self.sim.model, self.render_quality)
            self._renderer = make_renderer(self.sim.model, int(width), int(height))
        return np.array(self.sim.render_frame(self._renderer), dtype=np.uint8, copy=True)

    def close_renderer(self):
        if self._renderer is not None and hasattr(self._renderer, "close"):
            self._renderer.close()
        self._renderer = None

    def close(self):
        self.close_renderer()
        if hasattr(self.sim, "close"):
            self.sim.close()


# the MjData fields that make up the simulation state (mj_forward recomputes the rest)
_DATA_FIELDS = ("time", "qpos", "qvel", "act", "ctrl", "qacc_warmstart", "xfrc_applied", "qfrc_applied",
                "mocap_pos", "mocap_quat")


def make_backend(name: str, params: CMDParams, n_envs: int, dt: float, substeps: int, options=None):
    if name == "analytic":
        return AnalyticBackend(params, n_envs, dt, substeps)
    if name == "mujoco":
        try:  # the batched MuJoCo backend and the envs' default MuJoCo options: cmd_env/mujoco/batch.py
            from cmd_env.mujoco.batch import ENV_DEFAULT_OPTIONS, MujocoBatch
        except ImportError as e:
            raise MissingDependencyError("mujoco", purpose=f"backend='mujoco' ({e})") from e
        options = {**ENV_DEFAULT_OPTIONS, **(options or {})}
        # every n_envs, 1 included: MujocoBatch(n_envs=1) is MujocoBackend's trajectory, bit for
        # bit (tests/mujoco/test_single_env_backend.py), at ~1.3x its speed (docs/mujoco.md "Speed")
        return MujocoBatch(params, n_envs, dt, substeps, options)
    raise ParameterError("backend", name, "one of ('analytic', 'mujoco')")
