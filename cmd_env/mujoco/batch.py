"""``MujocoBatch``: N MuJoCo roller models stepped in native threads -- the batched MuJoCo backend.

It implements the envs' ``Backend`` protocol (:class:`cmd_env.envs.backends.Backend`:
``set_params``, ``reset_state``, ``set_state``, ``get_state``, ``step(tau)``,
``state_derivative``, ``extra_constraints``, ``tipped``, ``model_params``, ``params_of``,
``render_pose``, ``close``) for ``n_envs >= 1`` robots, so the batched Gymnasium ``VectorEnv``
and SB3 ``VecEnv`` run on it with ``backend="mujoco"`` (``make_backend`` picks it for every
``n_envs``, 1 included: bit-identical to the single-model ``MujocoBackend`` and ~1.3x faster,
its end-of-period read-out being compiled). Per env it does exactly what the single-env ``MujocoBackend`` does in a control
period -- ``round(dt / timestep)`` physics steps (:meth:`MujocoCMD.advance`), then
:meth:`MujocoCMD.finish_period` (``mj_forward`` at the end of the period, for the
accelerations and contact forces the constraints read) -- so env ``i`` of a batch follows the
trajectory of a single env seeded the same way, bit for bit (tested against Gymnasium's
``SyncVectorEnv`` of single MuJoCo envs).

Threads: each env is its own :class:`~cmd_env.mujoco.sim.MujocoCMD` (own ``MjModel``: the
massless-roller emulation writes the roller damping into the model every step). A step runs
on ``n_threads`` threads -- the calling thread and ``n_threads - 1`` workers of a thread pool --
each taking the next env not yet taken (dynamic: the envs' periods cost more or less with their
contacts, so fixed chunks leave a thread idle at the end of a step). A
period's physics steps are one compiled call that releases the GIL for the whole period
(:func:`cmd_env.mujoco._fast.advance_current`, ``MujocoOptions.compiled_period``; the Python
loop, if it is off, releases it per MuJoCo call), with ``finish_period``'s rolling-friction
torque and ``mj_forward`` inside the same call (``advance(n, finish=True)``), and for the
benchmark model the env's end-of-period state, derivative and constraint rows too
(:meth:`MujocoCMD.period`: :meth:`MujocoCMD.read_rows`' arithmetic, its three products through
the BLAS functions numpy's ``matmul`` calls; bit-identical to
``get_state``/``body_acceleration``/``roll``/``wheel_normal_forces``). For the benchmark model
(the envs' default) each thread runs all its envs in one GIL-free compiled call
(:func:`cmd_env.mujoco._fast.period_chunk`: each thread takes the envs of its own segment first,
then those left in the others, by atomic counters: an env stays on one thread while the threads
keep pace, and a late thread takes fewer), which also sets their headings and blow-up flags; only an
env whose contacts the views did not cover finishes its period in Python
(:meth:`MujocoCMD._period_rest`); other models hold the GIL for a few Python statements between
their envs' periods. The batch's models evaluate no MuJoCo sensors and no
island discovery (:meth:`_make`: the envs read neither; same trajectories). ``mujoco.rollout``
is not used: it cannot run the per-step ``pre_step`` that the model needs between physics
steps. Results do not depend on ``n_threads`` (each model is stepped by one thread, in order;
tested).

Default options: the accelerometer sensor is off (``accelerometer_sensor=False``; the envs
read no sensor, and it costs ~8 % of a step; it changes no trajectory -- tested bit for bit);
pass ``options={"accelerometer_sensor": True}`` to keep it.
"""

from __future__ import annotations

import math
import os
import threading
import weakref
from queue import SimpleQueue

import mujoco
import numpy as np

from cmd_env.errors import ParameterError, StateShapeError
from cmd_env.model._fast import jit
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import _fast
from cmd_env.mujoco.builder import BENCHMARK_MODEL
from cmd_env.mujoco import sim as _sim
from cmd_env.mujoco.sim import MujocoCMD

#: options the envs' MuJoCo backends default to (any of them can be overridden through the env's
#: ``mujoco`` option): the benchmark model, without the accelerometer (the envs read no sensor)
ENV_DEFAULT_OPTIONS = {**BENCHMARK_MODEL, "accelerometer_sensor": False}

# the MjData fields that make up the simulation state (mj_forward recomputes the rest)
_DATA_FIELDS = ("time", "qpos", "qvel", "act", "ctrl", "qacc_warmstart", "xfrc_applied", "qfrc_applied",
                "mocap_pos", "mocap_quat")


#: MuJoCo stages the batch's models skip (see :meth:`MujocoBatch._make`)
_UNREAD = int(mujoco.mjtDisableBit.mjDSBL_SENSOR) | int(mujoco.mjtDisableBit.mjDSBL_ISLAND)


@jit
def _torque_flags(tau, tmax, clipped) -> bool:
    """Whether every torque is finite; ``clipped[i]``: some ``|tau[i, k]| > tmax[i]`` (what the
    motors' ``ctrlrange`` will clip: ``MujocoCMD.last_clipped``). One compiled call (the step's
    checks were five numpy calls). ``clipped`` is written only when every torque is finite."""
    for i in range(tau.shape[0]):
        for k in range(tau.shape[1]):
            if not math.isfinite(tau[i, k]):
                return False
    for i in range(tau.shape[0]):
        c = False
        for k in range(tau.shape[1]):
            c = c or abs(tau[i, k]) > tmax[i]
        clipped[i] = c
    return True


class _Job:
    """One call run by a :class:`_Workers` thread: :meth:`result` waits for it and returns its
    value or raises its exception."""

    __slots__ = ("_done", "finished", "value", "error")

    def __init__(self):
        self._done = threading.Lock()
        self._done.acquire()  # (released by the worker when the call has returned or raised)
        self.finished = False  # (set by the worker before that release)
        self.value = self.error = None

    def result(self):
        interrupted = None
        while not self.finished:  # (a KeyboardInterrupt here waits for the call all the same, then
            try:  # is raised; an interrupt right after the acquire finds the job finished)
                self._done.acquire()
                self._done.release()
            except BaseException as e:  # noqa: BLE001
                interrupted = e
        if interrupted is not None:
            raise interrupted
        if self.error is not None:
            raise self.error
        return self.value


def _wait_all(jobs):
    """Wait for every job, then raise the first one's exception, if any: no worker is left in
    its call when a step returns or raises."""
    first = None
    for job in jobs:
        try:
            job.result()
        except BaseException as e:  # noqa: BLE001
            if first is None:
                first = e
    if first is not None:
        raise first


class _Workers:
    """``n`` persistent worker threads, each with its own job queue: what ``MujocoBatch`` runs
    its other threads' share of a step on. A submit is a queue put and a lock: the
    ``ThreadPoolExecutor`` it replaces took 27-60 us per submit in the batched env's step
    (measured there, on cold caches: its future, locks and thread-count check), and the step
    of ``make_vec(..., num_envs=16)`` on 2 threads took 0.977-0.985x the time with these
    (paired, in one process). Daemon threads that hold no reference to the batch between jobs;
    they stop on :meth:`shutdown`, when this object is collected (a batch dropped without
    ``close``) and at exit."""

    def __init__(self, n: int):
        self._queues = [SimpleQueue() for _ in range(n)]
        self._threads = [threading.Thread(target=self._run, args=(q,), daemon=True, name=f"MujocoBatch-{k + 1}")
                         for k, q in enumerate(self._queues)]
        for t in self._threads:
            t.start()
        self._stop = weakref.finalize(self, _Workers._stop_queues, self._queues)

    @staticmethod
    def _stop_queues(queues):
        for q in queues:
            q.put(None)

    @staticmethod
    def _run(q):
        while True:
            job = q.get()
            if job is None:
                return
            box, fn, args = job
            try:
                box.value = fn(*args)
            except BaseException as e:  # noqa: BLE001 - (handed to the waiter: _Job.result)
                box.error = e
            finally:
                box.finished = True
                box._done.release()
            del job, box, fn, args  # (nothing of the batch kept while waiting for the next job)

    def submit(self, k: int, fn, *args) -> _Job:
        """Run ``fn(*args)`` on worker ``k`` (after the jobs queued on it before)."""
        box = _Job()
        self._queues[k].put((box, fn, args))
        return box

    def shutdown(self):
        self._stop()  # (once: a second call does nothing)
        for t in self._threads:
            t.join()


class MujocoBatch:
    """``n_envs`` MuJoCo robots advanced together by a thread pool (the batched MuJoCo backend).

    Args:
        params: parameters of every env (change per env with :meth:`set_params`).
        n_envs: number of robots (>= 1).
        dt: control period [s], a multiple of the MuJoCo timestep.
        substeps: ignored (MuJoCo's own timestep sets the physics steps; kept for the backend
            signature).
        options: :class:`~cmd_env.mujoco.builder.MujocoOptions` fields and ``n_rollers``, on top
            of :data:`ENV_DEFAULT_OPTIONS`.
        n_threads: worker threads (default ``min(n_envs, os.cpu_count())``).
    """

    supports_batch = True
    fused_step = False

    def __init__(self, params: CMDParams, n_envs: int, dt: float, substeps: int = 1, options=None,
                 n_threads: int | None = None):
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ParameterError("n_envs", n_envs, "an integer >= 1")
        if options is not None and not isinstance(options, dict):
            raise ParameterError("mujoco", options, "a dict of MujocoOptions fields (and n_rollers), or None")
        self.n_envs = int(n_envs)
        self.n_w = params.n_w
        self.dt = float(dt)
        self.options = {**ENV_DEFAULT_OPTIONS, **(options or {})}
        nt = min(self.n_envs, os.cpu_count() or 1) if n_threads is None else n_threads
        if isinstance(nt, bool) or not isinstance(nt, (int, np.integer)) or nt < 1:
            raise ParameterError("n_threads", n_threads, "an integer >= 1 or None")
        self.n_threads = int(min(nt, self.n_envs))
        self.render_quality = "fast"
        self._params = [params] * self.n_envs
        self.sims = [self._make(params) for _ in range(self.n_envs)]
        self.n_sub = self._substeps(self.sims[0])
        self._lam = np.broadcast_to(params.Lambda, (self.n_envs, 3, self.n_w)).copy()
        self._bad = np.zeros(self.n_envs, dtype=bool)
        self._some_bad = False  # (True if some _bad row may be True: set by the step that flags one)
        self._init_readout()
        self._dirty = [True]  # (some env's chunk item changed: MujocoCMD._drop_ci sets it)
        for i in range(self.n_envs):
            self._link(i)
        self._init_chunk()
        self._start_pool()
        self._renderer = None
        self._render_index = None

    def _link(self, i: int) -> None:
        """Env ``i``'s model keeps its ``last_clipped`` in row ``i`` of the batch's clip flags
        (written by the compiled torque check of every step) and reports a change of its chunk
        item to the batch."""
        s = self.sims[i]
        self._clipped[i] = s.last_clipped
        s._clip_buf = self._clipped[i:i + 1]
        s._batch_dirty = self._dirty
        self._dirty[0] = True

    def _init_chunk(self):
        """The envs' periods as :func:`cmd_env.mujoco._fast.period_chunk` calls (one per thread)
        when there are several envs and every env's period is the packed compiled call
        (``MujocoCMD._period_packed``);
        ``_items``: the typed list of their ``_chunk_item``, ``_item_objs`` the same objects
        (to see a change), ``None``: the per-env path (:meth:`_advance`)."""
        self._items = self._item_objs = None
        # (period_chunk's counters: the next env of each thread's segment, fallbacks, blow-ups)
        self._counter = np.zeros(self.n_threads + 2, dtype=np.int64)
        self._res = np.zeros(self.n_envs, dtype=np.int64)
        if self.n_envs < 2 or not all(s._period_packed for s in self.sims):
            return  # (one env: MujocoCMD.period, one call fewer to dispatch)
        from numba.typed import List

        objs = [s._chunk_item() for s in self.sims]
        items = List()
        try:
            for it in objs:
                items.append(it)
        except Exception:  # noqa: BLE001 - (items of different types: the per-env path)
            return
        self._items, self._item_objs = items, objs

    def _start_pool(self):
        # n_threads - 1 workers: the calling thread is the n-th (see step)
        self._pool = _Workers(self.n_threads - 1) if self.n_threads > 1 else None
        self._pool_pid = os.getpid()

    def _init_readout(self):
        """The end-of-period read-out: state (P, V), ``state_derivative`` rows (D),
        ``(|roll|, min normal force)`` rows (E), written by each env's worker right after its
        period (:meth:`_read_out`, compiled: :meth:`MujocoCMD.read_rows`); ``_stale``: the envs
        whose rows are not those of their current MuJoCo state (every state change adds one;
        they are read when asked for)."""
        n = self.n_envs
        self._P, self._V, self._D = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4))
        self._E = np.empty((n, 2))
        self._stale = set(range(n))
        self._tmax = np.array([p.tau_max for p in self._params])  # (the torque limits, for the clip flags)
        self._clipped = np.zeros(n, dtype=bool)

    # -------------------------------------------------------------- construction
    def _make(self, params):
        sim = MujocoCMD(params, **self.options)
        # what the envs never read is not evaluated: MuJoCo's sensors (the read-out takes qpos,
        # qvel, qacc and the contact forces; ``sim.sensors`` then raises) and island discovery
        # (the robot is one kinematic tree: one island, the solver's arithmetic the same).
        # Neither feeds back into the dynamics: trajectories, read-outs and constraint rows are
        # bit-identical to the single-model MujocoBackend's (tests/mujoco/test_single_env_backend.py),
        # ~5 % less per physics step (``bench_mujoco.py --variants``)
        sim.model.opt.disableflags |= _UNREAD
        sim._island = False
        return sim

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
                self._link(i)
                self._stale.add(i)
                self._lam[i] = params[j].Lambda
                self._tmax[i] = params[j].tau_max
                if self._render_index == i:
                    self.close_renderer()

    def model_params(self):
        if all(p == self._params[0] for p in self._params):
            return self._params[0]
        from cmd_env.model import CMDParamsBatch

        return CMDParamsBatch(self._params)

    def params_of(self, i: int) -> CMDParams:
        return self._params[i]

    @property
    def sim(self) -> MujocoCMD:
        """The one env's :class:`MujocoCMD` of a batch of one (``MujocoBackend.sim``'s role)."""
        if self.n_envs != 1:
            raise AttributeError(f"MujocoBatch.sim needs n_envs == 1 (this batch has {self.n_envs}); use .sims[i]")
        return self.sims[0]

    def lambda_matrix(self):
        return self._lam

    # -------------------------------------------------------------- state
    def _rows(self, idx, p, v):
        idx = np.asarray(idx, dtype=int).reshape(-1)
        p = np.asarray(p, dtype=float).reshape(len(idx), 4)
        v = np.asarray(v, dtype=float).reshape(len(idx), 4)
        return idx, p, v

    def reset_state(self, idx, p, v):
        """Start envs ``idx`` afresh from ``(p, v)`` (rows of shape (len(idx), 4)); their rows are
        read in the same call (``MujocoCMD.set_state``'s ``rows``)."""
        P, V, D, E = self._P, self._V, self._D, self._E
        for i, pi, vi in zip(*self._rows(idx, p, v)):
            i = int(i)
            self.sims[i].reset_to(pi, vi, (i, P, V, D, E))
            self._bad[i] = False
            self._stale.discard(i)

    def set_state(self, idx, p, v):
        """Change the state of envs ``idx`` mid-episode (pushes)."""
        for i, pi, vi in zip(*self._rows(idx, p, v)):
            self.sims[i].set_state(pi, vi)
            self._stale.add(i)

    def get_state(self, unwrap: bool = False):
        """``(p, v)``, (n_envs, 4) each (copies); ``unwrap``: continuous headings.

        After :meth:`step` the rows are those the workers read at the end of the period (the
        same ``MujocoCMD.get_state`` values, computed in the threads); rows of envs whose
        state was changed since are read now."""
        self._refresh()
        P, V = self._P.copy(), self._V.copy()
        if unwrap:
            P[:, 2] = [s._phi for s in self.sims]
        return P, V

    def _read_out(self, i):
        """Env ``i``'s rows (see :meth:`_init_readout`) from its current MuJoCo state."""
        self.sims[i].read_rows(i, self._P, self._V, self._D, self._E)
        self._stale.discard(i)

    def _refresh(self):
        """Read the stale envs' rows (none after a step: every env was read by its worker)."""
        if self._stale:
            for i in sorted(self._stale):
                self._read_out(i)

    # -------------------------------------------------------------- stepping
    def _advance(self, todo, tau, clipped):
        """Advance the envs that ``todo`` (an iterator shared by the threads: each env is taken
        by one thread) yields, each by one period, and read each one out."""
        n_sub, sims, bad, stale = self.n_sub, self.sims, self._bad, self._stale
        P, V, D, E = self._P, self._V, self._D, self._E
        for i in todo:
            s = sims[i]  # (its last_clipped: row i of clipped, _link)
            # the period (its physics and finish_period: one GIL-free call) and the env's rows,
            # read here in the worker, overlapping the other workers' physics (MujocoCMD.period)
            b = bad[i] = s.period(tau[i], n_sub, i, P, V, D, E)
            if b:
                self._some_bad = True
            stale.discard(i)

    def step(self, tau):
        """Advance every env by one control period with torques ``tau`` (n_envs, n_w).

        Returns ``(p, v)`` (n_envs, 4). An env whose MuJoCo state blew up (MuJoCo resets it
        and warns) gets NaN rows (and NaN derivatives), as ``MujocoBackend`` does.
        """
        self._step_all(tau)
        return self._state_rows()

    def _state_rows(self):
        """Copies of the step's ``(P, V)`` rows (every env was read out by its worker), NaN for
        the envs that blew up."""
        p, v = self._P.copy(), self._V.copy()
        if self._some_bad:
            p[self._bad] = np.nan
            v[self._bad] = np.nan
        return p, v

    def _step_all(self, tau):
        """:meth:`step`'s checks and periods (the rows are left in ``_P``, ``_V``, ``_D``, ``_E``)."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n_envs, self.n_w):
            raise StateShapeError(f"tau must have shape ({self.n_envs}, {self.n_w}); got {tau.shape}")
        clipped = self._clipped
        if not _torque_flags(tau, self._tmax, clipped):
            raise StateShapeError("tau contains NaN or inf")
        self._some_bad = False  # (every env's _bad is written by its period: set if one is True)
        if self._pool is not None and self._pool_pid != os.getpid():  # (a forked child: no workers)
            self._start_pool()
        if self._items is not None:
            self._step_chunked(np.ascontiguousarray(tau), clipped)
        elif self._pool is None:
            self._advance(range(self.n_envs), tau, clipped)
        else:
            todo = iter(range(self.n_envs))  # (a range iterator's next() is atomic under the GIL)
            # the workers and this thread take the next env from ``todo`` until none is left
            # (dynamic: an env's period costs more or less with its contacts, so fixed chunks
            # would leave a thread idle; this thread works instead of waiting for a wake-up)
            futures = [self._pool.submit(k, self._advance, todo, tau, clipped) for k in range(self.n_threads - 1)]
            try:
                self._advance(todo, tau, clipped)
            finally:
                _wait_all(futures)

    def _step_chunked(self, tau, clipped):
        """:meth:`_step_all`'s periods as one :func:`~cmd_env.mujoco._fast.period_chunk` call per
        thread (this one and ``n_threads - 1`` workers, taking envs from one shared counter;
        each env's heading and blow-up flag are set in that call), then, for an env whose
        contacts the views did not cover, the rest of its period in Python
        (:meth:`MujocoCMD._period_rest`) -- the same data and rows as :meth:`_advance` (tested)."""
        if _sim._BATCH not in _sim._SEEN:
            with _sim._notice(_sim._BATCH):
                return self._step_chunked(tau, clipped)
        sims, items, objs = self.sims, self._items, self._item_objs
        if self._dirty[0]:  # (some env's pack or contact binding changed: MujocoCMD._drop_ci)
            self._dirty[0] = False
            for i, s in enumerate(sims):
                ci = s._ci
                if ci is None or ci[2] is not objs[i]:
                    it = s._chunk_item()
                    try:
                        items[i] = it
                    except Exception:  # noqa: BLE001 - (an item of another type: the per-env path)
                        self._items = self._item_objs = None
                        return self._advance(range(self.n_envs), tau, clipped)
                    objs[i] = it
        P, V, D, E, res, n_sub = self._P, self._V, self._D, self._E, self._res, self.n_sub
        bad, counter, pool = self._bad, self._counter, self._pool
        counter.fill(0)
        nt = self.n_threads if pool is not None else 1
        args = (items, counter, tau, n_sub, P, V, D, E, res, bad)
        jobs = [] if pool is None else [pool.submit(t - 1, _fast.period_chunk, *args, t, nt) for t in range(1, nt)]
        try:
            _fast.period_chunk(*args, 0, nt)
        finally:
            _wait_all(jobs)
        # (the headings and the blow-up flags were set in the compiled periods, the envs'
        # last_clipped by the torque check: no per-env Python work here unless an env's contacts
        # were not covered by its views -- then the rest of its period in Python)
        if counter[nt]:
            for i in np.flatnonzero(res < 0).tolist():
                bad[i] = sims[i]._period_rest(int(res[i]), n_sub, i, P, V, D, E)
            self._some_bad = bool(bad.any())
        else:
            self._some_bad = bool(counter[nt + 1])
        self._stale.clear()

    def step_rows(self, tau):
        """:meth:`get_state`, :meth:`step` ``(tau)``, then :meth:`state_derivative`,
        :meth:`extra_constraints` and :meth:`tipped` -- ``(p0, v0, p, v, D, E, tipped)``, the
        same arrays as those five calls (tested) in one: what the env core reads around every
        MuJoCo step."""
        if self._stale:
            self._refresh()
        p0, v0 = self._P.copy(), self._V.copy()
        self._step_all(tau)
        p, v = self._state_rows()
        D, E = self._D.copy(), self._E.copy()
        if self._some_bad:
            D[self._bad] = np.nan
        return p0, v0, p, v, D, E, E[:, 0] > 0.2

    def state_derivative(self) -> np.ndarray:
        """(n_envs, 4) ``v_dot`` at the end of the last step (:meth:`MujocoCMD.body_acceleration`)."""
        self._refresh()
        D = self._D.copy()
        if self._bad.any():
            D[self._bad] = np.nan
        return D

    def extra_constraints(self) -> np.ndarray:
        """(n_envs, 2) ``(|roll| [rad], smallest wheel normal force [N])`` at the end of the
        last step (:meth:`MujocoCMD.roll`, :meth:`MujocoCMD.wheel_normal_forces`)."""
        self._refresh()
        return self._E.copy()

    # -------------------------------------------------------------- what the analytic state drops
    def tipped(self, threshold: float = 0.2) -> np.ndarray:
        """(n_envs,) bool: ``|roll| > threshold`` (fallen over sideways; ``MujocoCMD.tipped``)."""
        if threshold == 0.2:  # (the envs' call: the |roll| column of the read-out)
            self._refresh()
            return self._E[:, 0] > 0.2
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

    # -------------------------------------------------------------- pickling
    def __getstate__(self):
        """Parameters, options and every env's MuJoCo state (models are built again on
        unpickling; the thread pool and GL context are made afresh)."""
        d = self.__dict__.copy()
        d["_data"] = [{k: np.array(getattr(s.data, k)) for k in _DATA_FIELDS} for s in self.sims]
        d["_phi"] = [s._phi for s in self.sims]
        for k in ("sims", "_pool", "_renderer", "_P", "_V", "_D", "_E", "_stale", "_tmax", "_clipped", "_items",
                  "_item_objs", "_counter", "_res", "_dirty", "_pool_pid"):
            d.pop(k, None)
        return d

    def __setstate__(self, d):
        data, phis = d.pop("_data"), d.pop("_phi")
        self.__dict__.update(d)
        self._renderer = None
        self._render_index = None
        self.sims = [self._make(p) for p in self._params]
        self._init_readout()
        self._dirty = [True]
        for i in range(self.n_envs):
            self._link(i)
        for s, fields, phi in zip(self.sims, data, phis):
            for k, val in fields.items():
                if k == "time":
                    s.data.time = float(val)
                else:
                    getattr(s.data, k)[...] = val
            s._phi = phi
            s.forward()
        self._init_chunk()
        self._start_pool()

    # -------------------------------------------------------------- rendering / closing
    def render_pose(self, index, width, height):
        if self._renderer is None or self._render_index != index:
            self.close_renderer()
            from cmd_env.envs.render import set_render_quality
            from cmd_env.mujoco.render import make_renderer

            set_render_quality(self.sims[index].model, self.render_quality)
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
            self._pool.shutdown()
            self._pool = None
