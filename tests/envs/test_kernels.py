"""The compiled step kernels against second implementations and known answers.

* the fused step (``cmd_env.envs._fused``: one call on the analytic backend, ``tail`` on MuJoCo)
  against the separate kernels (``CMDCore.use_fused = False``), bit for bit, every task, action
  mode and robustness option;
* an action of any real dtype against the same numbers cast to float64 (``check_action``);
* ``CMDCore.result_of(i)`` (written out by hand) against row ``i`` of ``CMDCore.result()``
  (built from the layout table), values, keys and Python types;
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
from cmd_env.envs.registration import TASKS
from cmd_env.model import _fast


INFO_KEYS = {"t", "tracking_error", "constraint_values", "violations", "cost", "reward_terms", "tau",
             "tau_demanded", "tau_saturated", "action_clipped", "fell", "tipped", "diverged", "push", "p", "v",
             "reference"}


def _same_bits(x, y) -> bool:
    """Same dtype, shape and bytes (NaN payloads and signed zeros included)."""
    x, y = np.asarray(x), np.asarray(y)
    return (x.dtype == y.dtype and x.shape == y.shape
            and np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes())


def _flat(info: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out.update(_flat(v, prefix + k + "."))
        else:
            out[prefix + k] = v
    return out


# ============================================================================ fused vs separate
class _Spy:
    """Stands in for the ``cmd_env.envs._fused`` module of a core: counts (or forbids) the
    fused calls and delegates everything else."""

    def __init__(self, module, forbid: bool):
        self._module = module
        self._forbid = forbid
        self.calls = {"step": 0, "tail": 0}

    def __getattr__(self, name):
        f = getattr(self._module, name)
        if name not in ("step", "tail"):
            return f

        def call(*args):
            if self._forbid:
                raise AssertionError(f"_fused.{name} ran with use_fused = False")
            self.calls[name] += 1
            return f(*args)

        return call


def _core_state(core):
    be = core.backend
    return dict(t=core.t, steps=core.steps, tau_act=core.tau_act, delay_buf=core.delay_buf, last_obs=core.last_obs,
                next_push=core.next_push, push_count=core.push_count, R=core.task.R, p=be.get_state()[0],
                v=be.get_state()[1])


def _fused_and_separate(envs):
    """The cores of two identical envs, the second switched to the separate kernels; spies
    count the fused calls (and forbid them on the separate one)."""
    fused, sep = (e.unwrapped.core for e in envs)
    sep.use_fused = False
    spy_f, spy_s = _Spy(fused._fused, forbid=False), _Spy(sep._fused, forbid=True)
    fused._fused, sep._fused = spy_f, spy_s
    return fused, sep, spy_f


def _assert_same_info(info1, info2, k):
    i1, i2 = _flat(info1), _flat(info2)
    assert i1.keys() == i2.keys()
    for key in i1:
        assert _same_bits(i1[key], i2[key]), f"info[{key!r}] at step {k}"


@pytest.mark.parametrize("with_robust", [False, True], ids=["plain", "robust"])
@pytest.mark.parametrize("action_mode", ["torque", "u", "w"])
@pytest.mark.parametrize("task", list(TASKS))
def test_fused_step_equals_separate_kernels(task, action_mode, with_robust, robust):
    kw = dict(max_episode_steps=25, action_mode=action_mode)
    if with_robust:
        kw["robustness"] = robust
    envs = [gym.make_vec(f"cmd_env/{task}-v0", num_envs=3, vectorization_mode="vector_entry_point", **kw)
            for _ in range(2)]
    fused, sep, spy_f = _fused_and_separate(envs)
    o1, _ = envs[0].reset(seed=7)
    o2, _ = envs[1].reset(seed=7)
    assert _same_bits(o1, o2)
    gen = np.random.default_rng(5)
    dones = 0
    for k in range(60):
        a = gen.uniform(-1.1, 1.1, envs[0].action_space.shape)
        if k % 2:
            a = a.astype(np.float32)  # both kernel specialisations
        r1, r2 = envs[0].step(a), envs[1].step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), r1[:4], r2[:4]):
            assert _same_bits(x, y), f"{name} at step {k}"
        _assert_same_info(r1[4], r2[4], k)
        dones += int(np.sum(r1[2] | r1[3]))
    s1, s2 = _core_state(fused), _core_state(sep)
    for key in s1:
        assert _same_bits(s1[key], s2[key]), key
    assert spy_f.calls == {"step": 60, "tail": 0}  # the fused path really ran (analytic: one call)
    assert dones >= 3  # resets (time limits, falls) were exercised
    for e in envs:
        e.close()


def test_fused_tail_equals_separate_kernels_on_mujoco(robust):
    # MuJoCo: command + backend step in Python, then _fused.tail vs post_step/task/finish
    pytest.importorskip("mujoco")
    kw = dict(robustness=dict(robust, param_randomization={}, roller_friction_scale=None), action_mode="u")
    envs = [gym.make("cmd_env/Position-MuJoCo-v0", **kw) for _ in range(2)]
    _, _, spy_f = _fused_and_separate(envs)
    o1, _ = envs[0].reset(seed=4)
    o2, _ = envs[1].reset(seed=4)
    assert _same_bits(o1, o2)
    gen = np.random.default_rng(2)
    for k in range(15):
        a = gen.uniform(-1.1, 1.1, 3).astype(np.float32)
        r1, r2 = envs[0].step(a), envs[1].step(a)
        assert _same_bits(r1[0], r2[0]) and r1[1:4] == r2[1:4], k
        _assert_same_info(r1[4], r2[4], k)
    assert spy_f.calls == {"step": 0, "tail": 15}
    for e in envs:
        e.close()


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
    from cmd_env.envs import trajectories
    kernels = [_kernels.command, _kernels.post_step, _kernels.observe, _kernels.finish, _kernels.segment_update,
               _fast.rk4_tau, trajectories.evaluate_into]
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
def test_subclass_overriding_observe_error_runs_its_own_code():
    """A subclass that overrides the Python methods is not run through the built-in kernels."""
    from cmd_env.envs import _fused
    from cmd_env.envs.config import make_config
    from cmd_env.envs.core import CMDCore
    from cmd_env.envs.position import PositionTask

    class Shifted(PositionTask):
        def observe_error(self, S, tobs, err, sel=slice(None)):
            super().observe_error(S, tobs, err, sel)
            tobs[:, 3] = 7.0  # e_x_body
            err[:, 0] = 0.0

    assert _fused.module_for(PositionTask) is not None and _fused.module_for(Shifted) is None
    core = CMDCore(Shifted, make_config("position", {}), n_envs=2)
    obs0 = core.reset(np.arange(2), np.array([5, 6], dtype=np.uint64))
    obs, _, _, _, info = core.step(np.zeros((2, 4)))
    assert (obs0[:, 5 + 3] == 7.0).all() and (obs[:, 5 + 3] == 7.0).all()
    assert (info["tracking_error"][:, 0] == 0.0).all() and (info["tracking_error"][:, 1] != 0.0).all()


def test_task_without_kernels_has_no_task_observation():
    """The base Task (no reference, no tracking error) runs: zero-width task parts."""
    from cmd_env.envs.config import make_config
    from cmd_env.envs.core import CMDCore
    from cmd_env.envs.tasks import Task

    class Bare(Task):
        config_name = "balance"

    core = CMDCore(Bare, make_config("balance", {"reward": {"track_scale": []}}), n_envs=3)
    obs0 = core.reset(np.arange(3), np.array([1, 2, 3], dtype=np.uint64))
    obs, r, _, _, info = core.step(np.zeros((3, 4)))
    assert obs0.shape == obs.shape == (3, 5) and info["tracking_error"].shape == (3, 0)
    # no tracking error: the tracking term is w_track * exp(0)
    np.testing.assert_allclose(info["reward_terms"]["tracking"], core.cfg.reward.w_track)


def test_rejected_action_changes_nothing():
    """A non-finite action raises before any state changes, on both kernel paths."""
    for fused in (True, False):
        env = gym.make("cmd_env/Trajectory-v0", disable_env_checker=True)
        env.reset(seed=2)
        core = env.unwrapped.core
        core.use_fused = fused
        for _ in range(30):
            env.step(np.full(4, 0.1, np.float32))
        before = (core.task.R.copy(), core.t.copy(), core.backend.X.copy(), core.tau_act.copy())
        with pytest.raises(Exception, match="NaN or inf"):
            env.step(np.array([np.nan, 0, 0, 0], np.float32))
        after = (core.task.R, core.t, core.backend.X, core.tau_act)
        assert all(np.array_equal(x, y) for x, y in zip(before, after)), fused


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
