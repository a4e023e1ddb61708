"""``MujocoBatch``: N MuJoCo roller models stepped in native threads, with the backend API.

The same methods as ``cmd_env.envs.backends.MujocoBackend`` (``set_params``, ``reset_state``,
``set_state``, ``get_state``, ``step(tau)``, ``tipped``, ``lambda_matrix``, ``model_params``,
``params_of``, ``render_pose``, ``close``) for ``n_envs >= 1`` robots, so a batched env can
use it where the analytic batch is used (``supports_batch = True``).

Each env is its own :class:`~cmd_env.mujoco.sim.MujocoCMD` (own ``MjModel``: the
massless-roller emulation writes the roller damping into the model each step). One control
period is ``n_sub = dt / timestep`` physics steps; the envs are split into ``n_threads``
contiguous chunks, each advanced by one worker thread of a pool: ``MujocoCMD.pre_step`` (numpy,
holds the GIL) then ``mujoco.mj_step`` (releases the GIL while it runs, so the chunks' physics
overlaps on several cores). ``mujoco.rollout`` is not used: it cannot run the per-step
``pre_step`` (massless rollers, rolling-friction torque) that the model needs.

Results do not depend on ``n_threads`` (each model is stepped by one thread, in order; tested).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import mujoco

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco.sim import MujocoCMD

_BAD = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)


class MujocoBatch:
    """``n_envs`` MuJoCo robots advanced together by a thread pool.

    Args:
        params: parameters of every env (change per env with :meth:`set_params`).
        n_envs: number of robots (>= 1).
        dt: control period [s], a multiple of the MuJoCo timestep.
        substeps: ignored (MuJoCo's own timestep sets the physics steps; kept for the backend
            signature).
        options: :class:`~cmd_env.mujoco.builder.MujocoOptions` fields and ``n_rollers``.
        n_threads: worker threads (default ``min(n_envs, os.cpu_count())``).
    """

    supports_batch = True

    def __init__(self, params: CMDParams, n_envs: int, dt: float, substeps: int = 1, options=None,
                 n_threads: int | None = None):
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ParameterError("n_envs", n_envs, "an integer >= 1")
        self.n_envs = int(n_envs)
        self.n_w = params.n_w
        self.dt = float(dt)
        self.options = dict(options or {})
        nt = min(self.n_envs, os.cpu_count() or 1) if n_threads is None else n_threads
        if isinstance(nt, bool) or not isinstance(nt, (int, np.integer)) or nt < 1:
            raise ParameterError("n_threads", n_threads, "an integer >= 1 or None")
        self.n_threads = int(min(nt, self.n_envs))
        self._params = [params] * self.n_envs
        self.sims = [self._make(params) for _ in range(self.n_envs)]
        self.n_sub = self._substeps(self.sims[0])
        self._lam = np.broadcast_to(params.Lambda, (self.n_envs, 3, self.n_w)).copy()
        bounds = np.linspace(0, self.n_envs, self.n_threads + 1).round().astype(int)
        self._chunks = [range(bounds[k], bounds[k + 1]) for k in range(self.n_threads)]
        self._pool = ThreadPoolExecutor(self.n_threads) if self.n_threads > 1 else None
        self._renderer = None
        self._render_index = None

    # -------------------------------------------------------------- construction
    def _make(self, params):
        return MujocoCMD(params, **self.options)

    def _substeps(self, sim) -> int:
        n = int(round(self.dt / sim.dt))
        if n < 1 or abs(n * sim.dt - self.dt) > 1e-9 * max(1.0, self.dt):
            raise ParameterError("dt", self.dt, f"a multiple of the MuJoCo timestep {sim.dt} s "
                                 "(or pass options={'timestep': ...})")
        return n

    # -------------------------------------------------------------- parameters
    def set_params(self, idx, params):
        for j, i in enumerate(np.asarray(idx, dtype=int).reshape(-1)):
            if params[j] != self._params[i]:
                self._params[i] = params[j]
                self.sims[i] = self._make(params[j])
                self._lam[i] = params[j].Lambda
                if self._render_index == i:
                    self.close_renderer()

    def model_params(self):
        if all(p == self._params[0] for p in self._params):
            return self._params[0]
        from cmd_env.model import CMDParamsBatch

        return CMDParamsBatch(self._params)

    def params_of(self, i: int) -> CMDParams:
        return self._params[i]

    def lambda_matrix(self):
        return self._lam

    # -------------------------------------------------------------- state
    def _rows(self, idx, p, v):
        idx = np.asarray(idx, dtype=int).reshape(-1)
        p = np.asarray(p, dtype=float).reshape(len(idx), 4)
        v = np.asarray(v, dtype=float).reshape(len(idx), 4)
        return idx, p, v

    def reset_state(self, idx, p, v):
        """Start envs ``idx`` afresh from ``(p, v)`` (rows of shape (len(idx), 4))."""
        for i, pi, vi in zip(*self._rows(idx, p, v)):
            self.sims[i].reset()
            self.sims[i].set_state(pi, vi)

    def set_state(self, idx, p, v):
        """Change the state of envs ``idx`` mid-episode (pushes)."""
        for i, pi, vi in zip(*self._rows(idx, p, v)):
            self.sims[i].set_state(pi, vi)

    def get_state(self, unwrap: bool = False):
        """``(p, v)``, (n_envs, 4) each (copies); ``unwrap``: continuous headings."""
        P = np.empty((self.n_envs, 4))
        V = np.empty((self.n_envs, 4))
        for i, s in enumerate(self.sims):
            P[i], V[i] = s.get_state(unwrap)
        return P, V

    # -------------------------------------------------------------- stepping
    def _advance(self, chunk, tau):
        n_sub = self.n_sub
        for i in chunk:
            s = self.sims[i]
            m, d = s.model, s.data
            d.ctrl[s.index.actuators] = tau[i]
            s.last_clipped = bool(np.any(np.abs(tau[i]) > s.params.tau_max))
            s.advance(n_sub)

    def _bad(self):
        return np.array([sum(int(s.data.warning[int(k)].number) for k in _BAD) for s in self.sims])

    def step(self, tau):
        """Advance every env by one control period with torques ``tau`` (n_envs, n_w).

        Returns ``(p, v)`` (n_envs, 4). An env whose MuJoCo state blew up (MuJoCo resets it
        and warns) gets NaN rows, as ``MujocoBackend`` does.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n_envs, self.n_w):
            raise StateShapeError(f"tau must have shape ({self.n_envs}, {self.n_w}); got {tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise StateShapeError("tau contains NaN or inf")
        before = self._bad()
        if self._pool is None:
            self._advance(range(self.n_envs), tau)
        else:
            for f in [self._pool.submit(self._advance, c, tau) for c in self._chunks]:
                f.result()
        p, v = self.get_state()
        bad = self._bad() > before
        p[bad] = np.nan
        v[bad] = np.nan
        return p, v

    # -------------------------------------------------------------- what the analytic state drops
    def tipped(self, threshold: float = 0.2) -> np.ndarray:
        """(n_envs,) bool: ``|roll| > threshold`` (fallen over sideways)."""
        return np.array([s.tipped(threshold) for s in self.sims])

    def roll(self) -> np.ndarray:
        """(n_envs,) roll angles [rad]."""
        return np.array([s.roll() for s in self.sims])

    def wheel_normal_forces(self) -> np.ndarray:
        """(n_envs, n_w) wheel normal forces [N] (0: lifted off)."""
        return np.array([s.wheel_normal_forces() for s in self.sims])

    def applied_torque(self) -> np.ndarray:
        """(n_envs, n_w) torques MuJoCo applied in the last physics step [N m]."""
        return np.array([s.applied_torque() for s in self.sims])

    # -------------------------------------------------------------- rendering / closing
    def render_pose(self, index, width, height):
        if self._renderer is None or self._render_index != index:
            self.close_renderer()
            from cmd_env.mujoco.render import make_renderer

            self._renderer = make_renderer(self.sims[index].model, int(width), int(height))
            self._render_index = index
        return np.array(self.sims[index].render_frame(self._renderer), dtype=np.uint8, copy=True)

    def close_renderer(self):
        if self._renderer is not None and hasattr(self._renderer, "close"):
            self._renderer.close()
        self._renderer = None
        self._render_index = None

    def close(self):
        self.close_renderer()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
