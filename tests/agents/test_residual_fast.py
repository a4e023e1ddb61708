"""The batched compiled backstepping base (agents/residual_fast.py) against the per-env path.

Second implementation: the same ResidualVecEnv with ``compiled_base=False`` -- one
``baseline_policy`` per env, each called on its own observation row (the controller classes of
baselines/backstepping.py) -- stepped in lockstep with the compiled one on the same seeds and
agent actions. Everything the learner sees must be bit-identical: observations, rewards, dones,
every info entry (terminal observations, base_failed messages, base actions)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

from agents.residual import ResidualVecEnv
from agents.vec import make_gym_vector_env
from cmd_env.errors import ConvergenceError, ParameterError


def _base(env_id, env_kwargs, **gains):
    import cmd_env.envs  # noqa: F401
    from cmd_env.evaluation.entries import baseline_policy

    return baseline_policy(gymnasium.make(env_id, **env_kwargs), "backstepping", **gains)


def _pair(env_id, n, env_kwargs, seed, **gains):
    out = []
    for compiled in (False, True):
        v = ResidualVecEnv(make_gym_vector_env(env_id, n, env_kwargs), base_factory=lambda: _base(env_id, env_kwargs,
                           **gains), agent_dt=0.01, compiled_base=compiled)
        v.seed(seed)
        out.append(v)
    assert [v.base_path for v in out] == ["per-env", "compiled"]
    return out


def _lockstep(envs, steps, amp, seed=1):
    """Step both envs on the same random agent actions; assert identical results; counts."""
    obs = [v.reset() for v in envs]
    assert np.array_equal(obs[0], obs[1])
    rng = np.random.default_rng(seed)
    dones = failures = 0
    kinds = set()
    n = envs[0].num_envs
    for t in range(steps):
        a = np.clip(amp * rng.standard_normal((n, 4)), -1, 1)
        (o0, r0, d0, i0), (o1, r1, d1, i1) = (v.step(a) for v in envs)
        assert np.array_equal(o0, o1), f"agent step {t}: observations differ by {np.abs(o0 - o1).max():.3g}"
        assert np.array_equal(r0, r1) and np.array_equal(d0, d1), t
        for x, y in zip(i0, i1):
            assert x.keys() == y.keys(), t
            for key in x:
                if isinstance(x[key], np.ndarray):
                    assert np.array_equal(x[key], y[key]), (t, key)
                else:
                    assert x[key] == y[key], (t, key, x[key], y[key])
            if "base_failed" in x:
                failures += 1
                kinds.add(x["base_failed"].split(":")[0])
        dones += int(d0.sum())
    assert envs[0].n_inner_steps == envs[1].n_inner_steps
    return dones, failures, kinds


def test_compiled_base_equals_the_per_env_path_over_episodes_with_resets_and_base_errors():
    """BodyVelocity at 1 ms in 10 ms, short episodes (resets at inner steps inside an agent
    step), and a lean bound tight enough (theta_bar_p = 0.08 rad) that some references are
    refused at an episode start (InfeasibleError: that env's episode ends: a deferred row whose
    Python step raises) and at least one other step is deferred and completed by the Python
    path, the kernel going on from the state it left (seeded: 35 episode ends, 5 failures, 6
    deferred steps of 4060)."""
    envs = _pair("cmd_env/BodyVelocity-v0", 6, {"dt": 0.001, "max_episode_steps": 117}, seed=3, theta_bar_p=0.08)
    dones, failures, kinds = _lockstep(envs, 70, amp=1.0)
    fast = envs[1].compiled
    assert dones >= 20 and failures >= 1 and kinds == {"InfeasibleError"}, (dones, failures, kinds)
    assert envs[0].n_base_failures == envs[1].n_base_failures == failures
    # the Python path took the failing steps and at least one that succeeded; the kernel the rest
    assert failures < fast.n_deferred < 0.01 * envs[1].n_inner_steps, fast.n_deferred


def test_compiled_base_equals_the_per_env_path_on_inertial_velocity():
    """InertialVelocity (heading from sin/cos, the inertial laws (96)-(98); its episode starts
    are deferred to Python, the other steps compiled)."""
    envs = _pair("cmd_env/InertialVelocity-v0", 4, {"dt": 0.001, "max_episode_steps": 150}, seed=5)
    dones, _, _ = _lockstep(envs, 40, amp=0.7)
    assert dones >= 8
    fast = envs[1].compiled
    assert fast.inertial and 0 < fast.n_deferred < 0.1 * envs[1].n_inner_steps


def test_a_stiff_barrier_law_is_that_rows_convergence_error():
    """A velocity error that makes the w_1 barrier law need > MAX_SUBSTEPS substeps (K_v = 1e5)
    raises ConvergenceError on the per-env path; the compiled path defers that row to it: the
    same error for that env only, the other rows' actions bit-identical to their own bases."""
    from agents.residual_fast import CompiledBackstepping

    kw = {"dt": 0.001}
    env = gymnasium.make("cmd_env/BodyVelocity-v0", **kw)
    names = [s[0] for s in env.unwrapped.core.obs_spec]
    o, _ = env.reset(seed=0)
    rows = np.stack([o, o, o]).astype(np.float64)
    rows[1, names.index("v_x_ref")] = rows[1, names.index("v_x")] + 0.6  # |drive| = 6e4 -> stiff
    bases = [_base("cmd_env/BodyVelocity-v0", kw, K_v=1e5) for _ in range(3)]
    fast = CompiledBackstepping.from_policies([_base("cmd_env/BodyVelocity-v0", kw, K_v=1e5) for _ in range(3)])
    start = np.ones(3, dtype=bool)
    for step in range(3):  # the episode start, then two steps from the stored state
        a, errors = fast.actions(rows, start)
        for i, b in enumerate(bases):
            try:
                ref = b.predict(rows[i], episode_start=np.array([start[i]]))[0]
                assert errors[i] is None and np.array_equal(a[i], ref), (step, i)
            except ConvergenceError as exc:
                assert i == 1 and isinstance(errors[i], ConvergenceError) and str(errors[i]) == str(exc)
        assert errors[1] is not None
        start = np.array([False, True, False])  # (the failed env restarts, as the wrapper does)


def test_bases_the_kernel_does_not_cover_stay_on_the_per_env_path():
    """LQR and the position controller keep the generic path; asking for the compiled one is a
    ParameterError naming compiled_base."""
    kw = {"dt": 0.001}
    def lqr():
        from cmd_env.evaluation.entries import baseline_policy

        return baseline_policy(gymnasium.make("cmd_env/BodyVelocity-v0", **kw), "lqr")

    v = ResidualVecEnv(make_gym_vector_env("cmd_env/BodyVelocity-v0", 2, kw), base_factory=lqr, agent_dt=0.01)
    assert v.base_path == "per-env" and v.compiled is None
    pos = ResidualVecEnv(make_gym_vector_env("cmd_env/Position-v0", 2, kw),
                         base_factory=lambda: _base("cmd_env/Position-v0", kw), agent_dt=0.01)
    assert pos.base_path == "per-env"
    with pytest.raises(ParameterError, match="compiled_base"):
        ResidualVecEnv(make_gym_vector_env("cmd_env/BodyVelocity-v0", 2, kw), base_factory=lqr, agent_dt=0.01,
                       compiled_base=True)
