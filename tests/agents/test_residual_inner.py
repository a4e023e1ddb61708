"""The base at its own 1 ms inside a 10 ms agent step (agents/residual.py, k = 10 inner steps).

Second routes: single Gymnasium envs at 1 ms stepped by the base alone (the paper's
backstepping, per env), and the envs' own autoreset for the episode restart."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

from agents.policy import ResidualPolicy, SB3Policy
from agents.residual import ResidualVecEnv, inner_steps, zero_init_last_layer
from agents.vec import episode_counters, make_gym_vector_env, restart_episodes
from cmd_env.errors import ParameterError

ENV_ID = "cmd_env/BodyVelocity-v0"
DT = 0.001
K = 10
EP = 253  # inner steps per episode: not a multiple of K (the last agent step of an episode is short)


def _single(seed=None):
    import cmd_env.envs  # noqa: F401

    return gymnasium.make(ENV_ID, dt=DT, max_episode_steps=EP)


def _backstepping():
    from cmd_env.evaluation.entries import baseline_policy

    return baseline_policy(_single(), "backstepping")


def _reference_episodes(seed, n_episodes):
    """Episodes of one 1 ms env driven by backstepping alone: per episode, the observations
    (len + 1), rewards, costs, base actions, and whether it ended terminated."""
    env, base = _single(), _backstepping()
    out = []
    for e in range(n_episodes):
        obs, _ = env.reset(seed=seed if e == 0 else None)
        base.reset()
        O, R, C, A = [obs], [], [], []
        first = True
        while True:
            a, _ = base.predict(obs, episode_start=np.array([first]))
            first = False
            obs, r, te, tr, info = env.step(a)
            O.append(obs), R.append(r), C.append(info["cost"]), A.append(np.asarray(a, float))
            if te or tr:
                out.append(dict(obs=np.array(O), rew=np.array(R), cost=np.array(C), act=np.array(A), term=te))
                break
    return out


def _ppo_zero(venv):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, policy_kwargs={"net_arch": [16, 16]}, seed=0,
                device="cpu")
    zero_init_last_layer(model)
    return model


def test_inner_steps_checks_the_ratio():
    assert inner_steps(None, 0.001) == 1 and inner_steps(0.01, 0.001) == 10 and inner_steps(0.005, 0.005) == 1
    with pytest.raises(ParameterError, match="agent_dt"):
        inner_steps(0.0105, 0.001)
    with pytest.raises(ParameterError, match="agent_dt"):
        inner_steps(0.0005, 0.001)


def test_restart_equals_the_envs_own_autoreset():
    """An env stepped past its episode's end and restarted continues bit for bit as one that
    autoreset into the next episode and was never stepped since (every per-env state reset)."""
    kw = dict(dt=DT, max_episode_steps=20, robustness={"sensor_noise": {"v_x": 0.01}})
    a_env, b_env = (make_gym_vector_env(ENV_ID, 2, kw) for _ in range(2))
    a_env.reset(seed=3), b_env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(20):  # env 0 and 1 truncate (and autoreset) at step 20
        act = rng.uniform(-0.3, 0.3, (2, 4))
        oa, *_ = a_env.step(act)
        ob, *_ = b_env.step(act)
    np.testing.assert_array_equal(oa, ob)
    ep = episode_counters(a_env)
    for _ in range(3):  # discarded steps of a finished env
        a_env.step(rng.uniform(-1, 1, (2, 4)))
    obs0 = restart_episodes(a_env, np.array([0]), ep[[0]])
    np.testing.assert_array_equal(obs0[0], ob[0])
    assert not np.array_equal(a_env.unwrapped._obs[1], ob[1])  # env 1 was not restarted
    for _ in range(30):  # across the next truncation too
        act = rng.uniform(-0.3, 0.3, (2, 4))
        oa, ra, ta, tra, ia = a_env.step(act)
        ob, rb, tb, trb, ib = b_env.step(act)
        np.testing.assert_array_equal(oa[0], ob[0])
        assert ra[0] == rb[0] and ta[0] == tb[0] and tra[0] == trb[0]
        assert ia["cost"][0] == ib["cost"][0]


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-base", "per-env-base"])
def test_zero_initialised_residual_is_backstepping_at_1ms_in_a_10ms_agent_step(compiled):
    """ResidualVecEnv (k = 10, one backstepping per env: the batched compiled base of
    agents/residual_fast.py, and the per-env path) with a zero-initialised PPO == the
    base alone stepping single 1 ms envs: every agent-step observation is the base-alone run's
    inner observation 10 j of that episode, rewards / costs the inner averages, the episode
    ends where the base-alone episode ends (inner step 253: a 3-step last agent step),
    terminal observation included, and the next episode starts at the next agent step."""
    n = 2
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, n, {"dt": DT, "max_episode_steps": EP}),
                          base_factory=_backstepping, scale=0.3, agent_dt=0.01, compiled_base=compiled)
    assert venv.k == K and venv.agent_dt == pytest.approx(0.01)
    assert venv.base_path == ("compiled" if compiled else "per-env")
    model = _ppo_zero(venv)
    venv.seed(11)
    obs = venv.reset()
    refs = [_reference_episodes(11 + i, 2) for i in range(n)]
    ep_of, pos = [0] * n, [0] * n  # per env: episode index, inner step within it
    for i in range(n):
        np.testing.assert_array_equal(obs[i], refs[i][0]["obs"][0])
    n_steps = (EP + K - 1) // K + 5  # through the first episode's end and into the second
    for _ in range(n_steps):
        action, _ = model.predict(obs, deterministic=True)
        assert np.all(action == 0.0)
        obs, rew, done, infos = venv.step(action)
        for i in range(n):
            ref = refs[i][ep_of[i]]
            j0, j1 = pos[i], min(pos[i] + K, EP)
            assert infos[i]["inner_steps"] == j1 - j0
            np.testing.assert_allclose(infos[i]["base_action"], ref["act"][j1 - 1], rtol=0, atol=1e-9)
            assert rew[i] == np.float32(ref["rew"][j0:j1].sum() / K)
            assert infos[i]["cost"] == pytest.approx(ref["cost"][j0:j1].sum() / K, abs=1e-12)
            if j1 == EP:
                assert done[i] and infos[i]["TimeLimit.truncated"] == (not ref["term"])
                np.testing.assert_array_equal(infos[i]["terminal_observation"], ref["obs"][EP])
                ep_of[i], pos[i] = ep_of[i] + 1, 0
                np.testing.assert_array_equal(obs[i], refs[i][ep_of[i]]["obs"][0])
            else:
                assert not done[i]
                pos[i] = j1
                np.testing.assert_allclose(obs[i], ref["obs"][j1], rtol=0, atol=1e-9)
    assert all(e == 1 for e in ep_of)
    assert venv.n_inner_steps == n * (EP + K * (n_steps - (EP + K - 1) // K))
    venv.close()


class _LinearAgent:
    """A fixed nonzero agent (any Policy): ``a = clip(W o)``."""

    def __init__(self, obs_dim=11, seed=1):
        self.W = 0.5 * np.random.default_rng(seed).standard_normal((4, obs_dim))

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.clip(np.asarray(observation, np.float64) @ self.W.T, -1, 1).astype(np.float32), None

    def reset(self):
        pass


def test_evaluation_policy_composes_as_the_training_env():
    """ResidualPolicy(hold=10) stepping a single 1 ms env (as cmd-bench eval does) == the
    training env with the same nonzero agent: same agent-step observations and rewards across
    an episode boundary -- the entry is scored as it was trained."""
    agent = _LinearAgent()
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, 1, {"dt": DT, "max_episode_steps": 95}),
                          base_factory=_backstepping, scale=0.3, agent_dt=0.01)
    venv.seed(5)
    obs = venv.reset()
    env = gymnasium.make(ENV_ID, dt=DT, max_episode_steps=95)
    pol = ResidualPolicy(_backstepping(), agent, scale=0.3, hold=K)
    assert pol.dt == DT
    o, _ = env.reset(seed=5)
    pol.reset()
    first, acc, ended = True, 0.0, 0
    for _ in range(25):  # two episodes of 95 inner steps: 9 full agent steps and one of 5 each
        a_agent, _ = agent.predict(obs)
        obs, rew, done, infos = venv.step(a_agent)
        acc = 0.0
        for _ in range(infos[0]["inner_steps"]):
            a, _ = pol.predict(o, episode_start=np.array([first]))
            first = False
            o, r, te, tr, _ = env.step(a)
            acc += r
        assert rew[0] == np.float32(acc / K)
        if done[0]:
            ended += 1
            assert te or tr
            np.testing.assert_array_equal(infos[0]["terminal_observation"], o)
            o, _ = env.reset()
            first = True
        np.testing.assert_array_equal(obs[0], o)
    assert ended == 2


def test_a_base_failure_at_an_inner_step_ends_only_that_episode(linear_base):
    """Per-env bases: env i's base raising at inner step f ends env i's episode there
    (terminated, the failed-on observation, the average of the inner rewards before it); the
    others go on; the failed env starts, at the next agent step, the episode its own autoreset
    would give. Second route: single 1 ms envs driven by the same (stateless) base alone."""
    def factory():
        b = linear_base(fail_theta=0.15)
        b.dt = DT
        return b

    n, limit = 3, 3000
    refs = []
    for i in range(n):  # the inner step f at which env i's base meets |theta_p| > 0.15
        env, base = _single(), linear_base()
        o, _ = env.reset(seed=i)
        O, R = [o], []
        while abs(o[0]) <= 0.15 and len(R) < limit:
            o, r, te, tr, _ = env.step(base.predict(o)[0])
            O.append(o), R.append(r)
            assert not (te or tr)
        start1, _ = env.reset()
        refs.append(dict(f=len(R), obs=O, rew=R, start1=start1))
    assert all(r["f"] < limit for r in refs) and len({r["f"] // K for r in refs}) > 1
    venv = ResidualVecEnv(make_gym_vector_env(ENV_ID, n, {"dt": DT, "max_episode_steps": EP * 100}),
                          base_factory=factory, agent_dt=0.01)
    venv.seed(0)
    obs = venv.reset()
    for step in range(max(r["f"] for r in refs) // K + 1):
        obs, rew, done, infos = venv.step(np.zeros((n, 4), dtype=np.float32))
        for i, ref in enumerate(refs):
            if step < ref["f"] // K:
                assert not done[i] and "base_failed" not in infos[i]
            elif step == ref["f"] // K:
                j = ref["f"] % K
                assert done[i] and "InfeasibleError" in infos[i]["base_failed"]
                assert infos[i]["TimeLimit.truncated"] is False and infos[i]["inner_steps"] == j
                np.testing.assert_array_equal(infos[i]["terminal_observation"], ref["obs"][ref["f"]])
                assert rew[i] == np.float32(sum(ref["rew"][ref["f"] - j:ref["f"]]) / K)
                np.testing.assert_array_equal(obs[i], ref["start1"])
    assert venv.n_base_failures == n
    venv.close()


def test_inner_steps_need_the_batched_env(linear_base):
    import cmd_env.envs  # noqa: F401

    sync = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", dt=DT,
                              vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP})
    b = linear_base()
    b.dt = DT
    with pytest.raises(ParameterError, match="vector_env"):
        ResidualVecEnv(sync, base=b, env_dt=DT, agent_dt=0.01)
    with pytest.raises(ParameterError, match="base.dt"):
        ResidualVecEnv(make_gym_vector_env(ENV_ID, 2, {"dt": DT}), base=linear_base(), agent_dt=0.01)


def test_training_run_records_the_agent_period(tmp_path, tiny_conf, linear_base):
    """A residual run at env dt = 1 ms trains its agent at the task's default 10 ms and loads
    back as a ResidualPolicy holding the agent for 10 base periods."""
    from agents.checkpoint import read_run_config
    from agents.policy import load_policy
    from agents.train import TrainConfig, train

    b = linear_base()
    b.dt = DT
    conf = tiny_conf("ppo", n_timesteps=64, n_envs=2, n_steps=32, batch_size=64, env_kwargs={"dt": DT})
    s = train(TrainConfig(algo="ppo", env_id=ENV_ID, conf_file=conf, run_dir=str(tmp_path / "res"),
                          progress=False, tensorboard=False, eval_episodes=0), base_policy=b)
    assert s["timesteps"] == 64
    cfg = read_run_config(tmp_path / "res")
    assert cfg["dt"] == DT and cfg["residual_agent_dt"] == 0.01
    pol = load_policy(tmp_path / "res", base=b)
    assert isinstance(pol, ResidualPolicy) and pol.hold == K and pol.dt == DT
    assert isinstance(pol.agent, SB3Policy)
