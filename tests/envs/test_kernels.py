"""The compiled step kernels against second implementations and known answers.

* every env ID, single and batched, every action mode and robustness option, against rollouts
  recorded with the code before the named-state refactor (``tests/data/env_rollouts.npz``, bit
  for bit: ``test_reference_rollouts``);
* an action of any real dtype against the same numbers cast to float64 (``check_action``);
* ``CMDCore.result_of(i)`` (generated from the layout table) against row ``i`` of
  ``CMDCore.result()`` (read through the table), values, keys and Python types;
* ``CMDCore.vector_result(mask)`` (generated) against ``result()`` masked by the vector env's
  ``_mask_info`` (keys in order, values bit for bit, one mask array);
* the generated ``unpack``/``record`` against the Python reading of the same layout table;
* splitmix64 against the published test vectors of Vigna's ``splitmix64.c``, and
  ``rng.uniform`` / ``rng.derive`` against a numpy re-implementation of their docstrings;
* the interpreted fallback (``CMD_BENCH_NO_NUMBA=1``, a subprocess) against the compiled kernels,
  a normal rollout and a diverging step (flagged, without floating-point warnings);
* ``trajectories.evaluate_into`` (``sel``) against the closed forms of the module
  docstring written out in numpy.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cmd_env
import cmd_env.envs  # noqa: F401  (registers the IDs)
from cmd_env.envs import rng
from cmd_env.envs import trajectories as trj
from cmd_env.model import _fast


INFO_KEYS = {"t", "tracking_error", "constraint_values", "violations", "cost", "reward_terms", "tau",
             "tau_demanded", "tau_saturated", "action_clipped", "fell", "tipped", "diverged", "push", "p", "v",
             "reference"}


def _same_bits(x, y) -> bool:
    """Same dtype, shape and bytes (NaN payloads and signed zeros included)."""
    x, y = np.asarray(x), np.asarray(y)
    return (x.dtype == y.dtype and x.shape == y.shape
            and np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes())


# ============================================================================ recorded rollouts
def _load_rollouts():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "data" / "env_rollouts.py"
    spec = importlib.util.spec_from_file_location("env_rollouts", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_reference_rollouts():
    """Every task, single and batched (both autoreset modes), every action mode, every
    robustness option, 1 ms and 10 ms: the same bits as the rollouts recorded with the code
    before the named-state refactor (main 6899c7f; tests/data/README.md)."""
    mod = _load_rollouts()
    got = mod.rollouts()
    with np.load(mod.FIXTURE) as z:
        want = {k: z[k] for k in z.files}
    assert got.keys() == want.keys()
    bad = [k for k in want if not _same_bits(got[k], want[k])]
    assert not bad, f"{len(bad)} arrays differ, e.g. {bad[:5]}"


def test_generated_unpack_reads_the_layout_table():
    """The compiled ``unpack``/``record`` (generated text) hand out the same memory as the
    Python reading of the table (``_layout.views``, ``record_columns``)."""
    from cmd_env.envs import _layout as L

    env = gym.make("cmd_env/Trajectory-v0", robustness={"action_delay": 0.03})
    core = env.unwrapped.core
    s, w = core.fused_module.unpack(core._W, core._J)
    py = L.views(core._W, core._J)
    for name in L.Work._fields:
        x, y = getattr(w, name), getattr(py, name)
        assert x.shape == y.shape and x.ctypes.data == y.ctypes.data, name
    assert (s.n, s.nw, s.nd, s.delay, s.tau_max, s.dt) == (1, 4, 3, 3, core.tau_max, 0.01)
    F, B = np.zeros(core._fshape), np.zeros(core._bshape, dtype=bool)
    rec = core.fused_module.record(F, B, core._J)
    for name, (buf, a, width) in core._cols.items():
        col = getattr(rec, name)
        A = F if buf == "F" else B
        assert col.ctypes.data == A[:, a:].ctypes.data and col.size == width, name
    env.close()


@pytest.mark.parametrize("dtype", [np.float16, np.longdouble, np.dtype(">f8"), np.int16],
                         ids=["float16", "longdouble", "big-endian-float64", "int16"])
@pytest.mark.parametrize("action_mode", ["torque", "u", "w"])
def test_any_real_action_dtype_equals_its_float64_cast(dtype, action_mode):
    # check_action accepts every real dtype ("fiu") and works in float64: an action of another
    # real dtype steps exactly like the same numbers cast to float64 first (no push: BodyVelocity
    # has none by default, so the compiled path gets the action as given)
    envs = [gym.make("cmd_env/BodyVelocity-v0", action_mode=action_mode) for _ in range(2)]
    for e in envs:
        e.reset(seed=1)
    gen = np.random.default_rng(4)
    for k in range(3):
        a = (gen.uniform(-1.1, 1.1, envs[0].action_space.shape) * (3 if dtype == np.int16 else 1)).astype(dtype)
        r1 = envs[0].step(a)
        r2 = envs[1].step(a.astype(np.float64))
        assert _same_bits(r1[0], r2[0]) and r1[1:4] == r2[1:4], (k, dtype)
    for e in envs:
        e.close()


# ============================================================================ result_of(i)
def _check_row(row: dict, batched: dict, i: int, where: str):
    assert row.keys() == batched.keys(), where
    for key, b in batched.items():
        r = row[key]
        if isinstance(b, dict):
            assert type(r) is dict and r.keys() == b.keys(), f"{where} {key}"
            for kk in b:
                _check_value(r[kk], b[kk], i, f"{where} {key}.{kk}")
        else:
            _check_value(r, b, i, f"{where} {key}")


def _check_value(r, b, i, where):
    assert isinstance(b, np.ndarray), where
    if b.ndim == 1:  # one number per env: a Python scalar of the matching kind
        want = {"f": float, "b": bool, "i": int, "u": int}[b.dtype.kind]
        assert type(r) is want, f"{where}: {type(r).__name__}, expected {want.__name__}"
        assert _same_bits(np.asarray(r, dtype=b.dtype), b[i]), where
    else:
        assert type(r) is np.ndarray, where
        assert _same_bits(r, b[i]), where


@pytest.mark.parametrize("task,action_mode", [("Balance", "torque"), ("BodyVelocity", "w"),
                                              ("InertialVelocity", "u"), ("Position", "torque"),
                                              ("Trajectory", "u")])
def test_result_of_is_row_i_of_result(task, action_mode, robust):
    venv = gym.make_vec(f"cmd_env/{task}-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        max_episode_steps=15, robustness=robust, action_mode=action_mode)
    core = venv.unwrapped.core
    n = core.n
    core.reset(np.arange(n), np.array([11, 2**63 + 12, 13], dtype=np.uint64))
    gen = np.random.default_rng(3)
    episode = 100
    seen_done = False
    for k in range(40):
        core.advance(gen.uniform(-1.1, 1.1, (n, core.action_dim)))
        obs, rew, term, trunc, info = core.result()
        assert INFO_KEYS <= info.keys()
        if task == "Trajectory":
            assert {"reference_velocity", "path"} <= info.keys()
            assert info["path"].dtype.kind == "i"
        for i in range(n):
            o_i, r_i, te_i, tr_i, info_i = core.result_of(i)
            where = f"step {k} env {i}"
            assert type(o_i) is np.ndarray and _same_bits(o_i, obs[i]), where
            # a row of that step's fresh observation array, never of the core's persistent state
            assert not np.shares_memory(o_i, core._W) and not np.shares_memory(o_i, core.last_obs), where
            assert type(r_i) is float and _same_bits(np.float64(r_i), rew[i]), where
            assert type(te_i) is bool and te_i == term[i], where
            assert type(tr_i) is bool and tr_i == trunc[i], where
            _check_row(info_i, info, i, where)
        done = np.nonzero(term | trunc)[0]
        if done.size:
            seen_done = True
            episode += 1
            core.reset(done, np.full(done.size, episode, dtype=np.uint64))
    assert seen_done
    venv.close()


def _same_masked(got, want, mask, where):
    assert list(got) == list(want), where  # (the same keys in the same order, masks included)
    for key, w in want.items():
        g = got[key]
        if key.startswith("_"):
            assert g is mask and _same_bits(w, mask), (where, key)
        elif isinstance(w, dict):
            _same_masked(g, w, mask, f"{where} {key}")
        else:
            assert type(g) is np.ndarray and g.dtype == w.dtype and _same_bits(g, w), (where, key)


@pytest.mark.parametrize("env_id,action_mode", [("Balance-v0", "torque"), ("Position-v0", "w"),
                                                ("Trajectory-v0", "u"), ("BodyVelocity-MuJoCo-v0", "torque")])
def test_vector_result_is_result_with_the_vector_masks(env_id, action_mode):
    """The batched env's generated builder against the table-reading ``result()`` and the
    Gymnasium mask helper it replaces in ``CMDVectorEnv.step`` (the MuJoCo env: the roll and
    lift-off constraints in its dicts, so other active names)."""
    from cmd_env.envs.vector import _mask_info

    venv = gym.make_vec(f"cmd_env/{env_id}", num_envs=3, vectorization_mode="vector_entry_point",
                        max_episode_steps=12, action_mode=action_mode)
    core = venv.unwrapped.core
    core.reset(np.arange(3), np.array([5, 6, 7], dtype=np.uint64))
    gen = np.random.default_rng(4)
    for k in range(4):
        core.advance(gen.uniform(-1.0, 1.0, (3, core.action_dim)))
        mask = np.array([True, k % 2 == 0, False])
        mask.flags.writeable = False
        obs, rew, term, trunc, info = core.result()
        want = _mask_info(info, mask)
        g_obs, g_rew, g_term, g_trunc, got = core.vector_result(mask)
        _same_masked(got, want, mask, f"step {k}")
        assert g_obs is obs
        for g, w in ((g_rew, rew), (g_term, term), (g_trunc, trunc)):
            assert g.dtype == w.dtype and _same_bits(g, w), k
            assert not np.shares_memory(g, core._F) and not np.shares_memory(g, core._B), k  # (fresh copies)
    venv.close()


def test_single_env_info_equals_batched_row(robust):
    # the single env (CMDEnv.step -> result_of(0)) against env 0 of the batched env (result())
    kw = dict(max_episode_steps=50, robustness=robust, action_mode="u")
    env = gym.make("cmd_env/Trajectory-v0", **kw)
    venv = gym.make_vec("cmd_env/Trajectory-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    o1, _ = env.reset(seed=21)
    o2, _ = venv.reset(seed=21)
    assert _same_bits(o1, o2[0])
    gen = np.random.default_rng(8)
    for k in range(20):
        a = gen.uniform(-0.3, 0.3, (2, 3)).astype(np.float32)
        s1 = env.step(a[0])
        s2 = venv.step(a)
        assert _same_bits(s1[0], s2[0][0]) and _same_bits(np.float64(s1[1]), s2[1][0]), k
        assert s1[2] == s2[2][0] and s1[3] == s2[3][0], k
        if s1[2] or s1[3]:
            break
        batched = {key: val for key, val in s2[4].items() if not key.startswith("_")}
        batched = {key: ({kk: vv for kk, vv in val.items() if not kk.startswith("_")} if isinstance(val, dict)
                         else val) for key, val in batched.items()}
        _check_row(s1[4], batched, 0, f"step {k}")
    env.close()
    venv.close()


# ============================================================================ rng
GOLDEN = 0x9E3779B97F4A7C15
M64 = 2**64


def _np_mix(z):
    """The splitmix64 finaliser in plain numpy uint64 arithmetic (wrapping)."""
    z = np.asarray(z, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _np_derive(key, *salts):
    """``derive``'s docstring: ``z = mix(z + (s + 1) golden)`` for each salt in turn."""
    z = np.asarray(key, dtype=np.uint64)
    for s in salts:
        with np.errstate(over="ignore"):
            z = _np_mix(z + np.uint64((s + 1) * GOLDEN % M64))
    return z


def _np_uniform(key, stream, counter, n):
    """``uniform``'s docstring: number ``i`` of draw ``c`` is
    ``mix(derive(key, stream) + (c n + i + 1) golden) >> 11`` times 2^-53."""
    key = np.asarray(key, dtype=np.uint64)
    c = np.broadcast_to(np.asarray(counter, dtype=np.uint64), key.shape)
    base = _np_derive(key, stream)
    with np.errstate(over="ignore"):
        idx = c[:, None] * np.uint64(n) + np.arange(n, dtype=np.uint64)[None, :] + np.uint64(1)
        z = _np_mix(base[:, None] + idx * np.uint64(GOLDEN))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


def _splitmix_outputs(mix, seed, n):
    """splitmix64.c's next(): ``s += golden`` (mod 2^64), output ``mix(s)``."""
    states = [(seed + k * GOLDEN) % M64 for k in range(1, n + 1)]
    one_by_one = [int(mix(np.array([s], dtype=np.uint64))[0]) for s in states]
    batched = [int(x) for x in mix(np.array(states, dtype=np.uint64))]
    assert one_by_one == batched
    return batched


# Vigna, splitmix64.c (https://prng.di.unimi.it/splitmix64.c), published test vectors
SPLITMIX_VECTORS = {
    0: [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4],
    1234567: [6457827717110365317, 3203168211198807973, 9817491932198370423, 4593380528125082431,
              16408922859458223821],
}


@pytest.mark.parametrize("mix", [rng.mix, _np_mix], ids=["rng.mix", "test-numpy"])
def test_splitmix64_published_vectors(mix):
    # the test's own numpy finaliser is anchored to the same vectors before it is used as a reference
    for seed, want in SPLITMIX_VECTORS.items():
        assert _splitmix_outputs(mix, seed, len(want)) == want


def test_mix_keeps_the_shape():
    z = np.array([[1, 2, 3], [4, 5, 2**64 - 1]], dtype=np.uint64)
    got = rng.mix(z)
    assert got.dtype == np.uint64 and got.shape == (2, 3) and np.array_equal(got, _np_mix(z))


KEYS = np.array([0, 1, 12345, 2**63 + 5, 2**64 - 1], dtype=np.uint64)


@pytest.mark.parametrize("n", [1, 3, 8])
@pytest.mark.parametrize("counter", [0, 7, "array"])
def test_uniform_matches_its_definition(counter, n):
    c = np.array([0, 1, 5, 1000, 3], dtype=np.uint64) if counter == "array" else counter
    for stream in (rng.STREAM_RESET, rng.STREAM_NOISE, 99):
        got = rng.uniform(KEYS, stream, c, n)
        want = _np_uniform(KEYS, stream, c, n)
        assert got.shape == (len(KEYS), n) and got.dtype == np.float64
        assert np.array_equal(got, want), (stream, counter, n)
        assert (got >= 0).all() and (got < 1).all()


@pytest.mark.parametrize("as_array", [False, True], ids=["int", "array"])
@pytest.mark.parametrize("counter", [2**53 + 1, 2**60 + 3, 2**64 - 2])
def test_uniform_large_counters(counter, as_array):
    # counters are uint64: the whole range, not only the float64-exact integers below 2^53
    c = np.full(len(KEYS), counter, dtype=np.uint64) if as_array else counter
    got = rng.uniform(KEYS, rng.STREAM_PUSH, c, 4)
    assert np.array_equal(got, _np_uniform(KEYS, rng.STREAM_PUSH, counter, 4))


def test_derive_matches_its_definition():
    for salts in [(3,), (1, 2), (7, 0, 2**40)]:
        got = rng.derive(KEYS, *salts)
        assert got.dtype == np.uint64 and np.array_equal(got, _np_derive(KEYS, *salts)), salts


# ============================================================================ interpreted fallback
_ROLLOUT = textwrap.dedent('''
    def rollout():
        import math
        import gymnasium as gym
        import numpy as np
        import cmd_env.envs  # noqa: F401

        out = {}
        for env_id, mode in (("cmd_env/BodyVelocity-v0", "torque"), ("cmd_env/Trajectory-v0", "u")):
            env = gym.make(env_id, action_mode=mode)
            obs, _ = env.reset(seed=123)
            m = env.action_space.shape[0]
            rec = {"obs": [obs.tolist()], "reward": [], "p": [], "v": [], "tau": [], "done": []}
            for k in range(30):
                a = np.array([0.25 * math.sin(0.37 * k + 1.3 * i) for i in range(m)], dtype=np.float32)
                obs, r, term, trunc, info = env.step(a)
                rec["obs"].append(obs.tolist())
                rec["reward"].append(r)
                rec["p"].append(info["p"].tolist())
                rec["v"].append(info["v"].tolist())
                rec["tau"].append(info["tau"].tolist())
                rec["done"].append(bool(term or trunc))
            env.close()
            out[env_id] = rec
        return out
''')

_DIVERGE = textwrap.dedent('''
    def rollout():
        import gymnasium as gym
        import numpy as np
        import cmd_env.envs  # noqa: F401

        # (tests/envs/test_env_physics.py::test_divergence_flag_never_nan) a torque limit that
        # blows the RK4 up in one step: flagged as divergence, the last finite observation
        env = gym.make("cmd_env/BodyVelocity-v0", constraints={"tau_limit": 1e7},
                       params={"preset": "paper", "tau_max": 1e7})
        obs0, _ = env.reset(seed=0)
        obs, r, term, trunc, info = env.step(np.ones(4, np.float32))
        env.close()
        return {"obs0": obs0.tolist(), "obs": obs.tolist(), "reward": r, "terminated": term,
                "diverged": info["diverged"], "fell": info["fell"], "p": info["p"].tolist()}
''')

_CHILD_MAIN = textwrap.dedent('''
    import json, sys, types, warnings
    import cmd_env
    from cmd_env.model import _fast
    from cmd_env.envs import _fused, _kernels, balance, body_velocity, inertial_velocity, position, trajectory
    from cmd_env.envs import rewards, trajectories
    kernels = [_kernels.command, _kernels.post_step, _kernels.observe, _kernels.report, _kernels.segment_update,
               _fast.rk4_tau, trajectories.evaluate_into, rewards.tracking_reward, rewards.fall_or_roll_over]
    kernels += [m.observe_error for m in (balance, body_velocity, inertial_velocity, position, trajectory)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = rollout()
    print(json.dumps({
        "available": _fast.AVAILABLE,
        "numba_imported": "numba" in sys.modules,
        "plain_functions": all(type(f) is types.FunctionType for f in kernels),
        "cmd_env_file": cmd_env.__file__,
        "runtime_warnings": sorted({f"{w.filename}:{w.lineno}: {w.message}" for w in caught
                                    if issubclass(w.category, RuntimeWarning) and "cmd_env" in w.filename}),
        "result": result,
    }))
''')


def _fallback_and_compiled(source: str):
    """``rollout()`` of ``source`` in a subprocess with ``CMD_BENCH_NO_NUMBA=1`` (checked to
    run without numba: plain-function kernels) and here with the compiled kernels."""
    assert _fast.AVAILABLE, "the parent compares against the compiled kernels"
    root = Path(cmd_env.__file__).resolve().parents[1]
    env = dict(os.environ, CMD_BENCH_NO_NUMBA="1")
    proc = subprocess.run([sys.executable, "-c", source + _CHILD_MAIN], cwd=root, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    child = json.loads(proc.stdout.strip().splitlines()[-1])
    assert child["available"] is False and child["numba_imported"] is False and child["plain_functions"]
    assert Path(child["cmd_env_file"]).resolve() == Path(cmd_env.__file__).resolve()
    ns = {}
    exec(source, ns)
    return child, ns["rollout"]()


def _assert_exact(got, want, where):
    # exact: the interpreted functions do the same IEEE operations in the same order (no
    # fastmath); on a libm whose sin/cos/exp differ from LLVM's, loosen this to
    # assert_allclose(rtol=1e-12, atol=1e-12)
    g, x = np.array(got), np.array(want)
    assert g.shape == x.shape and np.array_equal(g, x), f"{where}: max |diff| {np.max(np.abs(g - x))}"


def test_interpreted_fallback_equals_compiled_kernels():
    child, parent = _fallback_and_compiled(_ROLLOUT)
    for env_id, want in parent.items():
        got = child["result"][env_id]
        assert got["done"] == want["done"] and not any(want["done"]), env_id  # 30 upright steps
        for key in ("obs", "reward", "p", "v", "tau"):
            _assert_exact(got[key], want[key], f"{env_id} {key}")
    # the project treats RuntimeWarnings raised inside cmd_env as bugs (pyproject filterwarnings)
    assert child["runtime_warnings"] == []


def test_interpreted_fallback_divergence_is_flagged_quietly():
    child, want = _fallback_and_compiled(_DIVERGE)
    got = child["result"]
    assert want["terminated"] and want["diverged"] and not want["fell"] and want["obs"] == want["obs0"]
    for key in ("terminated", "diverged", "fell"):
        assert got[key] == want[key], key
    for key in ("obs0", "obs", "reward", "p"):
        _assert_exact(got[key], want[key], key)
    # divergence is detected, never reported as floating-point warnings (as with numba, and as
    # the numpy step did under np.errstate(all="ignore"))
    assert child["runtime_warnings"] == []


# ============================================================================ trajectories
def _warp_np(t, T):
    """``(s, s', s'')`` from the module docstring."""
    if T <= 0:
        return t.copy(), np.ones_like(t), np.zeros_like(t)
    before = t < T
    tc = np.where(before, t, 0.0)
    s = np.where(before, tc**3 / T**2 - tc**4 / (2 * T**3), t - T / 2)
    sd = np.where(before, 3 * tc**2 / T**2 - 2 * tc**3 / T**3, 1.0)
    sdd = np.where(before, 6 * tc / T**2 - 6 * tc**2 / T**3, 0.0)
    return s, sd, sdd


def _smooth_step(u):
    """S(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1], constant outside, and its derivatives."""
    inside = (u > 0) & (u < 1)
    uc = np.clip(u, 0.0, 1.0)
    return (10 * uc**3 - 15 * uc**4 + 6 * uc**5, np.where(inside, 30 * uc**2 - 60 * uc**3 + 30 * uc**4, 0.0),
            np.where(inside, 60 * uc - 180 * uc**2 + 120 * uc**3, 0.0))


def _paths_np(code, A, w, W, t, T):
    """pos, vel, acc (N, 3) from the docstring's closed forms, one path per row."""
    s, sd, sdd = _warp_np(t, T)
    f, d1, d2 = (np.zeros((len(t), 3)) for _ in range(3))
    for j in range(len(t)):
        a, om, sp, sj = A[j], w[j], W[j], s[j]
        sn, cs = np.sin(om * sj), np.cos(om * sj)
        name = trj.PATHS[code[j]]
        if name == "sideways":
            f[j], d1[j], d2[j] = (a * sn, 0, 0), (a * om * cs, 0, 0), (-a * om**2 * sn, 0, 0)
        elif name == "circle":
            f[j] = (a * sn, a * (1 - cs), 0)
            d1[j] = (a * om * cs, a * om * sn, 0)
            d2[j] = (-a * om**2 * sn, a * om**2 * cs, 0)
        elif name == "figure8":
            f[j] = (a * sn, a / 2 * np.sin(2 * om * sj), 0)
            d1[j] = (a * om * cs, a * om * np.cos(2 * om * sj), 0)
            d2[j] = (-a * om**2 * sn, -2 * a * om**2 * np.sin(2 * om * sj), 0)
        elif name == "pirouette":
            f[j], d1[j], d2[j] = (0, a * sn, sp * sj), (0, a * om * cs, sp), (0, -a * om**2 * sn, 0)
        else:  # gap: y = A s, phi = pi/2 (S((tau - 0.2P)/W) - S((tau - 0.2P - W - 0.3P)/W)), tau = s mod P
            P = 2 * np.pi / om
            tau = np.mod(sj, P)
            S1, dS1, ddS1 = _smooth_step(np.array([(tau - 0.2 * P) / sp]))
            S2, dS2, ddS2 = _smooth_step(np.array([(tau - 0.2 * P - sp - 0.3 * P) / sp]))
            f[j] = (0, a * sj, np.pi / 2 * (S1 - S2)[0])
            d1[j] = (0, a, np.pi / 2 * (dS1 - dS2)[0] / sp)
            d2[j] = (0, 0, np.pi / 2 * (ddS1 - ddS2)[0] / sp**2)
    return f, d1 * sd[:, None], d2 * (sd**2)[:, None] + d1 * sdd[:, None]


def _path_batch(n_rep=6):
    codes = np.repeat(np.arange(len(trj.PATHS), dtype=np.int64), n_rep)
    gen = np.random.default_rng(0)
    n = len(codes)
    A = gen.uniform(0.2, 0.8, n) * np.where(gen.uniform(size=n) < 0.5, -1.0, 1.0)
    w = 2 * np.pi / gen.uniform(8.0, 12.0, n)
    W = np.where(codes == trj.PATH_CODES["gap"], gen.uniform(1.0, 2.0, n), gen.uniform(-3.0, 3.0, n))
    t = np.tile(np.array([0.0, 0.7, 2.0, 3.3, 9.1, 17.45]), len(trj.PATHS))
    return codes, A, w, W, t


def _evaluate_into(codes, A, w, W, t, ramp, sel, fill=np.nan):
    n = len(t)
    pos, vel, acc = (np.full((n, 3), fill) for _ in range(3))
    trj.evaluate_into(codes, A, w, W, t, ramp, np.asarray(sel, dtype=np.int64), pos, vel, acc)
    return pos, vel, acc


@pytest.mark.parametrize("ramp", [2.0, 0.0])
def test_evaluate_into_all_envs_matches_the_closed_forms(ramp):
    codes, A, w, W, t = _path_batch()
    got = _evaluate_into(codes, A, w, W, t, ramp, [])
    want = _paths_np(codes, A, w, W, t, ramp)
    for g, x, name in zip(got, want, ("pos", "vel", "acc")):
        np.testing.assert_allclose(g, x, rtol=1e-12, atol=1e-12, err_msg=name)


def test_evaluate_into_sel_updates_only_those_rows():
    codes, A, w, W, t = _path_batch()
    sel = np.array([17, 3, 29, 0, 11])
    got = _evaluate_into(codes, A, w, W, t, 2.0, sel, fill=-7.0)
    want = _paths_np(codes, A, w, W, t, 2.0)
    rest = np.setdiff1d(np.arange(len(t)), sel)
    for g, x, name in zip(got, want, ("pos", "vel", "acc")):
        np.testing.assert_allclose(g[sel], x[sel], rtol=1e-12, atol=1e-12, err_msg=name)
        assert (g[rest] == -7.0).all(), name  # the other rows are untouched


# ============================================================================ custom tasks
def test_subclass_overriding_python_methods_is_refused():
    """A task's per-step work is its compiled kernels: overriding the Python methods instead
    (which the fused step would never call) is a TypeError at construction."""
    from cmd_env.envs.config import make_config
    from cmd_env.envs.core import CMDCore
    from cmd_env.envs.position import PositionTask

    class Shifted(PositionTask):
        def observe_error(self, S, tobs, err, sel=slice(None)):
            tobs[:, 3] = 7.0

    with pytest.raises(TypeError, match="overrides update/observe_error"):
        CMDCore(Shifted, make_config("position", {}), n_envs=2)


def test_kernel_not_importable_by_name_is_refused():
    from cmd_env.envs.config import make_config
    from cmd_env.envs.core import CMDCore
    from cmd_env.envs.position import PositionTask
    from cmd_env.model._fast import jit

    @jit
    def local_kernel(R, sel, S, tobs, err):  # a closure: the generated module cannot import it
        pass

    class Local(PositionTask):
        kernel = local_kernel

    with pytest.raises(TypeError, match="module-level function"):
        CMDCore(Local, make_config("position", {}), n_envs=1)


def test_task_without_kernels_has_no_task_observation():
    """A task with no reference and no tracking error (the base kernels) runs: zero-width
    task parts."""
    from cmd_env.envs.config import make_config
    from cmd_env.envs.core import CMDCore
    from cmd_env.envs.rewards import fall_or_roll_over, tracking_reward
    from cmd_env.envs.tasks import Task

    class Bare(Task):
        config_name = "balance"
        reward_kernel = tracking_reward
        termination_kernel = fall_or_roll_over

    core = CMDCore(Bare, make_config("balance", {"reward": {"track_scale": []}}), n_envs=3)
    obs0 = core.reset(np.arange(3), np.array([1, 2, 3], dtype=np.uint64))
    obs, r, _, _, info = core.step(np.zeros((3, 4)))
    assert obs0.shape == obs.shape == (3, 5) and info["tracking_error"].shape == (3, 0)
    # no tracking error: the tracking term is w_track * exp(0)
    np.testing.assert_allclose(info["reward_terms"]["tracking"], core.cfg.reward.w_track)


@pytest.mark.parametrize("env_id", ["cmd_env/Trajectory-v0", "cmd_env/Trajectory-MuJoCo-v0"])
def test_rejected_action_changes_nothing(env_id):
    """A non-finite action raises before any state changes (the fused step's command first)."""
    if "MuJoCo" in env_id:
        pytest.importorskip("mujoco")
    env = gym.make(env_id, disable_env_checker=True)
    env.reset(seed=2)
    core = env.unwrapped.core
    for _ in range(5):
        env.step(np.full(4, 0.1, np.float32))
    state = lambda: (core.task.R.copy(), core.t.copy(), *core.backend.get_state(), core.tau_act.copy())  # noqa: E731
    before = state()
    with pytest.raises(Exception, match="NaN or inf"):
        env.step(np.array([np.nan, 0, 0, 0], np.float32))
    assert all(np.array_equal(x, y) for x, y in zip(before, state()))
    env.close()


def test_mix_of_a_scalar_is_a_scalar():
    assert isinstance(rng.mix(np.uint64(5)), np.uint64)
    assert rng.mix(np.uint64(5)) == rng.mix(np.array([5], dtype=np.uint64))[0]


def test_single_env_returns_fresh_arrays_every_step():
    """The single env's observation and info arrays are views of that step's records: the next
    step, or a user writing into them, changes nothing else."""
    env = gym.make("cmd_env/Trajectory-v0")
    env.reset(seed=4)
    a = np.full(4, 0.2, np.float32)
    obs1, _, _, _, info1 = env.step(a)
    kept = obs1.copy()
    obs1[:] = 99.0  # a user normalising in place
    info1["p"][:] = 99.0
    obs2, _, _, _, info2 = env.step(a)
    assert not np.shares_memory(obs2, obs1) and not np.shares_memory(info2["p"], info1["p"])
    ref = gym.make("cmd_env/Trajectory-v0")
    ref.reset(seed=4)
    o1, *_ = ref.step(a)
    o2, *_, i2 = ref.step(a)
    assert np.array_equal(o1, kept) and np.array_equal(o2, obs2) and np.array_equal(i2["p"], info2["p"])
