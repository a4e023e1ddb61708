"""The compiled control period (``MujocoOptions.compiled_period``, ``_fast.advance_current``:
numba calling MuJoCo's C API) against the Python loop over the same MuJoCo functions -- a second
implementation, kept in ``MujocoCMD.advance`` (``compiled_period=False``) -- and against the
plain ``mj_forward`` + numpy pre-step + ``mj_step`` reference of ``test_fast.py``: every
trajectory bit for bit. And the batched backend's read-out in its workers against the per-env
values read afresh."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD, _fast
from cmd_env.mujoco.builder import MujocoOptions


P = CMDParams.paper()
V0 = np.array([0.6, 0.3, 1.5, 0.0])
P0 = np.array([0.1, -0.2, 0.3, 0.05])


def _pair(**options):
    a = MujocoCMD(P, **options)
    b = MujocoCMD(P, compiled_period=False, **options)
    for s in (a, b):
        s.set_state(P0, V0)
    return a, b


def _assert_same(a, b):
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    np.testing.assert_array_equal(a.data.qvel, b.data.qvel)
    np.testing.assert_array_equal(a.data.qacc_warmstart, b.data.qacc_warmstart)
    np.testing.assert_array_equal(a.model.dof_damping, b.model.dof_damping)
    np.testing.assert_array_equal(a.data.xfrc_applied, b.data.xfrc_applied)
    assert a.data.time == b.data.time and a._phi == b._phi


def test_the_c_api_is_available_and_its_mjdata_layout_matches_the_bindings():
    """On this install the compiled loop must be in use (else the speed-up silently vanishes):
    the library is the bindings' own and the two ``mjData`` scalars it reads are where the
    bindings have them, through a real trajectory (contacts come and go)."""
    assert _fast.c_api() is None
    s = MujocoCMD(P)
    assert s._compiled
    maps = Path("/proc/self/maps")
    if maps.exists():  # (Linux) one MuJoCo library mapped: the bindings' and ours are the same
        assert len({ln.split()[-1] for ln in maps.read_text().splitlines() if "libmujoco" in ln}) == 1
    ncon, cptr = _fast.data_scalars(s.data)
    s.set_state(P0, V0)
    seen = set()
    for k in range(30):
        s.step(np.array([0.3, -0.3, 0.2, -0.2]), 3)
        assert int(ncon[0]) == s.data.ncon
        seen.add(s.data.ncon)
        if s.data.ncon:
            assert int(cptr[0]) == _fast.contact_address(s.data)
    assert max(seen) > 0


def test_compiled_period_equals_the_python_loop_bit_for_bit():
    a, b = _pair()
    assert a._compiled and not b._compiled
    rng = np.random.default_rng(11)
    in_contact = 0
    for n in [10] * 40 + [1, 3, 7, 2]:  # 0.4 s of random 10 ms periods, then odd lengths
        tau = rng.uniform(-1, 1, P.n_w)
        a.step(tau, n)
        b.step(tau, n)
        in_contact += a.data.ncon > 0
        spin = np.abs(a.data.qvel[a.index.roller_dof]).max()
    # (unbalanced, it falls forward and bounces on the floor: contacts come and go)
    assert in_contact >= 20 and spin > 10
    _assert_same(a, b)
    assert a.warning_count() == 0 and np.isfinite(a.data.qpos).all()


def test_contacts_appearing_mid_period_are_bound_and_the_period_resumed():
    """Dropped from 5 mm: no contact at the first physics steps, so the compiled call stops at
    the landing step (unbound contact views), which is finished in Python, and resumes."""
    a, b = _pair()
    for s in (a, b):
        s.data.qpos[s.index.root_qpos + 2] += 0.005
        mujoco.mj_forward(s.model, s.data)
        assert s.data.ncon == 0
        s._cview = None  # (as a model that has never had a contact)
    a.step(np.full(P.n_w, 0.2), 60)
    b.step(np.full(P.n_w, 0.2), 60)
    assert a.data.ncon > 0 and a._cview is not None
    _assert_same(a, b)


@pytest.mark.parametrize("drop", [False, True])
def test_finish_inside_the_compiled_call_equals_finish_period_after_the_python_loop(drop):
    """``advance(n, finish=True)`` (the batch's period: ``finish_period``'s rolling-friction
    torque and ``mj_forward`` inside the GIL-free call) = the Python loop + ``finish_period()``,
    bit for bit, accelerations and contact forces included; ``drop``: the period is resumed after
    a landing step finished in Python, the last call then completes it with the finish."""
    a, b = _pair()
    for s in (a, b):
        if drop:
            s.data.qpos[s.index.root_qpos + 2] += 0.005
            mujoco.mj_forward(s.model, s.data)
            s._cview = None
    rng = np.random.default_rng(5)
    seen = set()
    for k in range(12):
        tau = 0.3 * rng.standard_normal(P.n_w)
        for s in (a, b):
            s.data.ctrl[s.index.actuators] = tau
        n = 60 if (drop and k == 0) else 10
        a.advance(n, finish=True)
        b.advance(n)
        b.finish_period()
        _assert_same(a, b)
        np.testing.assert_array_equal(a.data.qacc, b.data.qacc)
        np.testing.assert_array_equal(a.data.efc_force, b.data.efc_force)
        np.testing.assert_array_equal(a.wheel_normal_forces(), b.wheel_normal_forces())
        np.testing.assert_array_equal(a.body_acceleration(), b.body_acceleration())
        seen.add(a.data.ncon)
    assert max(seen) > 0
    # the compiled finish does run: mj_forward at the end state (qacc then differs from that of
    # the start of the last physics step, which a bare period leaves), qpos untouched
    c, e = MujocoCMD(P), MujocoCMD(P)
    for s in (c, e):
        s.set_state(P0, V0)
        s.data.ctrl[s.index.actuators] = tau
    c.advance(10)
    e.advance(10, finish=True)
    np.testing.assert_array_equal(c.data.qpos, e.data.qpos)
    assert not np.array_equal(c.data.qacc, e.data.qacc)


@pytest.mark.parametrize("integrator", ["implicitfast", "implicit"])
def test_compiled_period_with_the_other_integrators(integrator):
    a, b = _pair(integrator=integrator)
    rng = np.random.default_rng(2)
    for _ in range(10):
        tau = rng.uniform(-1, 1, P.n_w)
        a.step(tau, 10)
        b.step(tau, 10)
    _assert_same(a, b)


def test_env_loop_is_unchanged_by_the_compiled_period():
    """``BodyVelocity-MuJoCo-v0`` at 10 ms, and its batched VectorEnv: the same observations,
    rewards and constraint values bit for bit with and without the compiled period."""
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401

    out = []
    for compiled in (True, False):
        env = gym.make_vec("cmd_env/BodyVelocity-MuJoCo-v0", num_envs=2, vectorization_mode="vector_entry_point",
                           dt=0.01, episode_seconds=1.0, mujoco={"compiled_period": compiled})
        assert env.unwrapped.core.backend.sims[0]._compiled == compiled
        o, _ = env.reset(seed=3)
        rng = np.random.default_rng(2)
        rec = [o]
        for _ in range(30):
            o, r, te, tr, info = env.step(rng.uniform(-0.8, 0.8, env.action_space.shape).astype(np.float32))
            rec += [o, r, te, tr]
        rec.append(env.unwrapped.core.backend.extra_constraints())
        out.append(rec)
        env.close()
    for x, y in zip(*out):
        np.testing.assert_array_equal(x, y)


def test_compiled_period_option_is_validated_and_changes_no_physics_identity():
    with pytest.raises(ParameterError, match="compiled_period"):
        MujocoOptions(compiled_period="yes")
    with pytest.raises(ParameterError, match="compiled_period"):
        MujocoOptions(compiled_period=1)
    a, b = MujocoOptions(), MujocoOptions(compiled_period=False)
    assert a == b and hash(a) == hash(b) and repr(a) == repr(b) and "compiled_period" not in repr(a)
    assert b.compiled_period is False and MujocoOptions(compiled_period=np.bool_(True)).compiled_period is True


def test_batch_read_out_equals_the_envs_read_afresh():
    """``MujocoBatch`` reads state, derivative and constraints in its workers at the end of the
    period; after a push (``set_state``) the changed rows are read again. Both against the
    per-env ``MujocoCMD`` values."""
    from cmd_env.mujoco.batch import MujocoBatch

    b = MujocoBatch(P, 3, 0.01, n_threads=2)
    rng = np.random.default_rng(0)
    b.reset_state(np.arange(3), np.zeros((3, 4)), V0 + 0.01 * rng.standard_normal((3, 4)))

    def fresh():
        return (np.array([s.get_state()[0] for s in b.sims]), np.array([s.get_state()[1] for s in b.sims]),
                np.array([s.body_acceleration() for s in b.sims]),
                np.array([[abs(s.roll()), s.wheel_normal_forces().min()] for s in b.sims]),
                np.array([s.tipped() for s in b.sims]))

    for _ in range(3):  # (+-0.2 N m: every env keeps a wheel load to compare; the benchmark model's
        # stiff suspension lets a wheel leave the floor at +-0.5 N m from this turning start)
        b.step(rng.uniform(-0.2, 0.2, (3, P.n_w)))
        got = (*b.get_state(), b.state_derivative(), b.extra_constraints(), b.tipped())
        for x, y in zip(got, fresh()):
            np.testing.assert_array_equal(x, y)
        assert not np.array_equal(got[2], 0) and got[3][:, 1].max() > 0
    p, v = b.get_state()
    v[1, 0] += 0.5  # a push on env 1
    b.set_state([1], p[1:2], v[1:2])
    for x, y in zip((*b.get_state(), b.state_derivative(), b.extra_constraints(), b.tipped()), fresh()):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(b.get_state(unwrap=True)[0][:, 2], [s._phi for s in b.sims])
    assert b.tipped(0.5).shape == (3,)
    with pytest.raises(ParameterError, match="threshold"):
        b.tipped(2.0)
    b.close()


def test_compiled_wheel_forces_and_warning_counters_equal_the_python_reads():
    """``wheel_normal_forces`` (compiled ``mj_contactForce`` sums) and ``warning_count`` (a
    view of ``mjData.warning``) against the Python reads of a twin on the same trajectory,
    including a real blow-up (NaN velocity: MuJoCo warns and resets)."""
    a, b = _pair()
    rng = np.random.default_rng(8)
    for _ in range(15):
        tau = rng.uniform(-0.3, 0.3, P.n_w)
        a.step(tau, 10)
        b.step(tau, 10)
        assert a.data.ncon == b.data.ncon
        np.testing.assert_array_equal(a.wheel_normal_forces(), b.wheel_normal_forces())
    assert a.wheel_normal_forces().sum() > 0
    W = (P.m_p + P.n_w * P.m_w) * 9.81
    a.set_state(np.zeros(4), np.zeros(4))
    assert abs(a.wheel_normal_forces().sum() - W) < 0.05 * W  # at rest: the robot's weight
    assert a.warning_count() == b.warning_count() == 0
    for s in (a, b):
        s.data.qvel[s.index.roller_dof[0, 0]] = np.nan
        s.step(np.zeros(P.n_w), 2)
    assert a.warning_count() == b.warning_count() == 1


def test_address_table_entries_are_the_named_library_functions():
    """``_fast.FN[_F_<NAME>]`` is the address of ``<name>`` in the bindings' own MuJoCo library
    (looked up here by symbol, independently of the table), for every function the kernels
    call: the index constants are written out by hand beside the name list, so a reordering
    would call the wrong function."""
    import ctypes
    import glob
    import os

    assert _fast.c_api() is None
    lib = ctypes.CDLL(sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*")))[0])
    for name in _fast._FN_NAMES:
        idx = getattr(_fast, "_F_" + name.split("_", 1)[1].upper())
        want = ctypes.cast(getattr(lib, name), ctypes.c_void_p).value if hasattr(lib, name) else 0
        assert _fast.FN[idx] == want, name
    assert _fast.FN[_fast._F_GEMV] == ctypes.cast(_fast.BLAS[0], ctypes.c_void_p).value
    assert _fast.FN[_fast._F_DDOT] == ctypes.cast(_fast.BLAS[1], ctypes.c_void_p).value
    assert len(_fast.FN) == _fast._F_BLAS64 + 1


_CACHE_PROBE = """
import numpy as np
from cmd_env.model.params import CMDParams
from cmd_env.mujoco import _fast
from cmd_env.mujoco.batch import MujocoBatch

b = MujocoBatch(CMDParams.paper(), 1, 0.01, n_threads=1)
b.reset_state([0], np.zeros((1, 4)), np.array([[0.3, 0.2, 0.5, 0.0]]))
b.step(np.zeros((1, 4)))
s = b.sims[0]
assert s._period_packed, "the env's period is not the packed compiled call"
for f in (_fast.period_packed, _fast._make_pack):
    st = f.stats
    print(f.py_func.__name__, sum(st.cache_hits.values()), sum(st.cache_misses.values()))
"""


def test_compiled_period_is_loaded_from_numbas_disk_cache_in_a_new_process():
    """The kernels call MuJoCo and BLAS by addresses passed in (``_fast.FN``), not compiled in,
    and take their unchanging arguments as a StructRef (a jitclass type cannot be cached), so a
    second process loads them from disk instead of compiling them (~40 s per process when they
    were not cacheable). The first run may compile (a fresh checkout); the second must hit."""
    import subprocess
    import sys

    assert _fast.c_api() is None  # (as the first test: the compiled period is this install's)
    runs = [subprocess.run([sys.executable, "-c", _CACHE_PROBE], capture_output=True, text=True, timeout=600)
            for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr[-2000:]
    rows = dict((ln.split()[0], tuple(map(int, ln.split()[1:]))) for ln in runs[1].stdout.splitlines())
    assert rows == {"period_packed": (1, 0), "_make_pack": (1, 0)}, runs[1].stdout


def test_batch_chunked_periods_equal_the_per_env_path_bit_for_bit():
    """``MujocoBatch``'s periods as one ``_fast.period_chunk`` call per thread (envs taken from a
    shared atomic counter) against the per-env path (``_advance``: ``MujocoCMD.period`` per env,
    the second implementation): the data of every env, the rows, the unwrapped headings and the
    blow-up flags, over periods in which an env lands (its contacts appear with no views bound:
    the chunk returns ``k < 0`` for it and the period is finished in Python), one env is pushed,
    and one blows up (1e6 N m)."""
    from cmd_env.mujoco.batch import MujocoBatch

    n = 5
    pb = P.replace(tau_max=1e6)  # (no torque limit: env 4 can blow up)
    a = MujocoBatch(pb, n, 0.01, n_threads=2)
    b = MujocoBatch(pb, n, 0.01, n_threads=2)
    assert a._items is not None
    b._items = None  # (the per-env path)
    rng = np.random.default_rng(3)
    p0 = np.tile(P0, (n, 1)) + 0.02 * rng.standard_normal((n, 4))
    v0 = np.tile(V0, (n, 1)) + 0.05 * rng.standard_normal((n, 4))
    for x in (a, b):
        x.reset_state(np.arange(n), p0, v0)
        s = x.sims[2]  # env 2 dropped from 5 mm, as a model that has never had a contact
        s.data.qpos[s.index.root_qpos + 2] += 0.005
        mujoco.mj_forward(s.model, s.data)
        s._ru[0][0] = 0
        s._cview = None
        s._kv = None
        s._drop_ci()
        x._stale.add(2)
    fallbacks, late_fallbacks, blown = 0, 0, False
    for k in range(12):
        tau = rng.uniform(-0.3, 0.3, (n, P.n_w))
        if k == 8:
            tau[4] = 1e6
        if k == 5:  # a push on env 1
            for x in (a, b):
                p, v = x.get_state()
                v[1, 1] += 0.4
                x.set_state([1], p[1:2], v[1:2])
        got, want = a.step_rows(tau), b.step_rows(tau)
        fallbacks += int((a._res < 0).sum())
        late_fallbacks += int((a._res < 0).sum()) if k >= 6 else 0
        blown |= bool(a._bad[4])
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
        np.testing.assert_array_equal(a._bad, b._bad)
        for sa, sb in zip(a.sims, b.sims):
            for f in ("qpos", "qvel", "qacc", "xfrc_applied"):
                np.testing.assert_array_equal(getattr(sa.data, f), getattr(sb.data, f))
            assert sa._phi == sb._phi and sa.last_clipped == sb.last_clipped
    assert fallbacks >= 1  # (the landing env's period was finished in Python)
    # (and its contacts were bound then: the batch took its new item, no more fallbacks)
    assert late_fallbacks == 0 and a.sims[2]._ci is not None and a._item_objs[2] is a.sims[2]._ci[2]
    assert blown  # (env 4's period was flagged: NaN rows in that step, as in the per-env path)
    # an item of another type (MujocoCMD never makes one: a guard) turns the batch to the per-env path
    real = a.sims[1]._chunk_item()
    a.sims[1]._chunk_item = lambda: (real[0], real[1], np.zeros((1, 2)), *real[3:])
    a.sims[1]._drop_ci()  # (as a rebinding does: the batch asks for the item again)
    tau = rng.uniform(-0.3, 0.3, (n, P.n_w))
    for g, w in zip(a.step_rows(tau), b.step_rows(tau)):
        np.testing.assert_array_equal(g, w)
    assert a._items is None
    for x in (a, b):
        x.close()


def test_compiled_heading_update_equals_pythons_math_remainder():
    """``_fast.heading_from`` (the heading update inside the compiled period) against
    ``MujocoCMD._heading_from``'s ``phi + math.remainder(atan2(r3, r0) - phi, 2 pi)``: the same
    doubles on random headings of every magnitude, on exact multiples of pi (the half-way cases
    of the remainder), and NaN in, NaN out."""
    import math

    rng = np.random.default_rng(7)
    n = 20000
    phi = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 4, n)
    phi[::4] = rng.integers(-60, 60, phi[::4].size) * math.pi  # (atan2 - phi lands on odd multiples of pi)
    r3, r0 = rng.standard_normal(n), rng.standard_normal(n)
    r3[::8], r0[::8] = 0.0, -1.0  # (atan2 = pi exactly)
    for p, a, b in zip(phi.tolist(), r3.tolist(), r0.tolist()):
        want = p + math.remainder(math.atan2(a, b) - p, 2.0 * math.pi)
        got = _fast.heading_from(p, a, b)
        assert got == want, (p, a, b, got, want)
    assert math.isnan(_fast.heading_from(0.3, math.nan, 1.0))


def test_period_heading_from_the_compiled_call_equals_the_python_loop():
    """``MujocoCMD.period`` (one compiled call, which updates the unwrapped heading itself)
    against the same periods with ``compiled_period=False`` (the Python loop and
    ``_heading_from``): the unwrapped heading after every period of a robot turning through
    several turns, bit for bit, and the rows."""
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    a, b = _pair(**BENCHMARK_MODEL)
    assert a._period_packed and not b._period_packed
    for s in (a, b):  # (heading 2.5 rad, turning at 1.5 rad/s: past atan2's wrap at pi)
        s.set_state(P0 + [0.0, 0.0, 2.2, 0.0], V0)
    rows = [tuple(np.zeros((1, k)) for k in (4, 4, 4, 2)) for _ in range(2)]
    tau = np.array([0.25, -0.25, 0.25, -0.25])  # (a turn on the spot)
    for k in range(120):
        ba = a.period(tau, 5, 0, *rows[0])
        bb = b.period(tau, 5, 0, *rows[1])
        assert ba == bb and a._phi == b._phi
        for x, y in zip(*rows):
            np.testing.assert_array_equal(x, y)
    assert a._phi > np.pi + 0.1  # (it went past atan2's wrap)


@pytest.mark.parametrize("unbound", [False, True])
def test_reset_with_rows_in_the_compiled_call_equals_forward_and_read_rows(unbound):
    """``MujocoCMD.reset_to(p, v, rows)`` (what the batched backend's env resets call): on the
    envs' model the new state's ``forward`` and read-out run as one compiled call (the kernel's
    finish with no physics step) -- against ``reset_to(p, v)`` (the Python ``forward``) then
    ``read_rows``: the same data, rows and unwrapped heading bit for bit, and the same next
    periods. ``unbound``: the contact views are not bound (a model that never had a contact), so
    the compiled call cannot cover the contacts and ``forward`` runs instead."""
    from cmd_env.mujoco.builder import BENCHMARK_MODEL

    a, b = MujocoCMD(P, **BENCHMARK_MODEL), MujocoCMD(P, **BENCHMARK_MODEL)
    assert a._period_packed
    rows = [tuple(np.zeros((2, k)) for k in (4, 4, 4, 2)) for _ in range(2)]
    rng = np.random.default_rng(5)
    for s in (a, b):
        s.set_state(P0, V0)
    for k in range(3):  # (a little history: wheel angles, warm start, contact binding)
        tau = rng.uniform(-0.3, 0.3, P.n_w)
        a.period(tau, 10, 0, *rows[0])
        b.period(tau, 10, 0, *rows[1])
    if unbound:
        a._cview = None
        a._kv = None
        a._drop_ci()
    p1, v1 = np.array([0.4, -0.1, 7.0, -0.03]), np.array([0.5, -0.8, 2.5, 0.3])
    a.reset_to(p1, v1, (1, *rows[0]))
    b.reset_to(p1, v1)
    b.read_rows(1, *rows[1])
    assert a.data.ncon > 0 and (a._ru[0][0] == 1) != unbound  # (which path ran)
    for _ in range(4):
        for f in ("qpos", "qvel", "qacc", "qacc_warmstart", "xfrc_applied", "sensordata", "cacc", "cfrc_ext"):
            np.testing.assert_array_equal(getattr(a.data, f), getattr(b.data, f), err_msg=f)
        np.testing.assert_array_equal(a.data.efc_force[:a.data.nefc], b.data.efc_force[:b.data.nefc])
        for x, y in zip(*rows):
            np.testing.assert_array_equal(x, y)
        assert a._phi == b._phi == a.get_state(unwrap=True)[0][2]
        tau = rng.uniform(-0.3, 0.3, P.n_w)
        a.period(tau, 10, 1, *rows[0])
        b.period(tau, 10, 1, *rows[1])


def test_batch_segments_step_every_env_once_on_any_thread_count():
    """``_fast.period_chunk``'s segments (each thread takes its own envs first, then the others'):
    7 envs on 3 threads (segments of 2, 2 and 3 envs) equal the per-env path bit for bit, and one
    call alone, started at any segment, steps every env exactly once (every env's time advanced by
    one period)."""
    from cmd_env.mujoco.batch import MujocoBatch

    n = 7
    a = MujocoBatch(P, n, 0.01, n_threads=3)
    b = MujocoBatch(P, n, 0.01, n_threads=1)
    b._items = None  # (the per-env path)
    assert a._items is not None and a._counter.shape == (5,)
    rng = np.random.default_rng(11)
    v0 = np.tile(V0, (n, 1)) + 0.05 * rng.standard_normal((n, 4))
    for x in (a, b):
        x.reset_state(np.arange(n), np.tile(P0, (n, 1)), v0)
    for _ in range(3):
        tau = rng.uniform(-0.3, 0.3, (n, P.n_w))
        for g, w in zip(a.step_rows(tau), b.step_rows(tau)):
            np.testing.assert_array_equal(g, w)
    for home in range(3):
        t0 = np.array([s.data.time for s in a.sims])
        a._counter.fill(0)
        _fast.period_chunk(a._items, a._counter, np.zeros((n, P.n_w)), a.n_sub, a._P, a._V, a._D, a._E, a._res,
                           a._bad, home, 3)
        np.testing.assert_allclose([s.data.time for s in a.sims], t0 + 0.01, rtol=0, atol=1e-12)
        assert a._counter[:3].tolist() == [2 + 1, 2 + 1, 3 + 1]  # (each segment's counter ran past its end once)
    for x in (a, b):
        x.close()
