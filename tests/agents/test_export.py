"""Export: SB3 policies -> ONNX + numpy runtime equal to SB3's predict; controller bundles equal
the controllers they were exported from; metadata; typed errors."""

import json
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")
sb3 = pytest.importorskip("stable_baselines3")
pytest.importorskip("onnxruntime")

from agents.export import ExportError, export_controller, export_sb3  # noqa: E402
from cmd_env.hardware.runtime import BundleError, load_bundle  # noqa: E402

ENV = "cmd_env/BodyVelocity-v0"
TOL = 1e-5


@pytest.fixture(scope="module")
def logged_obs():
    """10^4 observations logged from the batched env under random actions (100 envs x 100 steps)."""
    from cmd_env.envs import make_sb3_vec_env

    venv = make_sb3_vec_env(ENV, 100, seed=3)
    rng = np.random.default_rng(0)
    obs = [venv.reset()]
    for _ in range(99):
        o, *_ = venv.step(rng.uniform(-1, 1, (100, venv.action_space.shape[0])).astype(np.float32))
        obs.append(o)
    venv.close()
    X = np.concatenate(obs).astype(np.float32)
    assert X.shape == (10_000, 11) and np.isfinite(X).all()
    return X


def _env():
    import gymnasium as gym

    return gym.make(ENV)


def _vecnormalize(seed=1):
    """A VecNormalize with non-trivial statistics (set directly: nothing is trained here)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    vn = VecNormalize(DummyVecEnv([_env]), clip_obs=5.0)
    rng = np.random.default_rng(seed)
    vn.obs_rms.mean = rng.normal(0, 0.3, 11)
    vn.obs_rms.var = rng.uniform(0.01, 2.0, 11)
    return vn


def _check_equal(model, path, X, normalize=None):
    ref, _ = model.predict(X if normalize is None else normalize(X), deterministic=True)
    for runtime in ("numpy", "onnx"):
        b = load_bundle(path, runtime)
        got, _ = b.predict(X)
        err = float(np.max(np.abs(got - ref)))
        assert err <= TOL, f"{runtime} runtime differs from SB3 predict by {err}"
        one, _ = b.predict(X[17])  # a single observation as well
        assert np.max(np.abs(one - ref[17])) <= TOL
    # the numpy runtime's single-observation pass (float32, folded normalisation, preallocated
    # buffers: what the robot runs) on every observation, one call each
    b = load_bundle(path, "numpy")
    assert b._single is not None
    single = np.stack([b.predict(x)[0] for x in X])
    err = float(np.max(np.abs(single - ref)))
    assert err <= TOL, f"single-observation pass differs from SB3 predict by {err}"
    a1, _ = b.predict(X[0])
    a2, _ = b.predict(X[1])
    assert a1 is not a2 and np.array_equal(a1, single[0])  # a fresh array per call, not a reused buffer


def test_ppo_with_vecnormalize_matches_predict(tmp_path, logged_obs):
    model = sb3.PPO("MlpPolicy", _env(), policy_kwargs=dict(net_arch=[64, 64]), seed=0, device="cpu")
    with torch.no_grad():  # untrained weights are ~0 at the output: widen them so the clip is exercised
        model.policy.action_net.weight.mul_(300.0)
    vn = _vecnormalize()
    path = export_sb3(model, ENV, tmp_path / "ppo", vecnormalize=vn)
    ref, _ = model.predict(vn.normalize_obs(logged_obs), deterministic=True)
    assert np.mean(np.abs(ref) == 1.0) > 0.05  # some actions hit the clip at +-1
    _check_equal(model, path, logged_obs, vn.normalize_obs)
    meta = json.loads((path / "metadata.json").read_text())
    assert meta["observation"]["normalization"]["clip_obs"] == 5.0
    assert meta["network"]["activations"] == ["tanh", "tanh", "identity"]
    assert meta["action"]["squash"] is False


def test_unfoldable_normalisation_falls_back_to_float64(tmp_path, logged_obs):
    """|mean| / std beyond MLPBundle.FOLD_LIMIT: no float32 fold (cancellation); the float64
    path serves single observations and still matches SB3."""
    from cmd_env.hardware.runtime import MLPBundle

    model = sb3.PPO("MlpPolicy", _env(), policy_kwargs=dict(net_arch=[64, 64]), seed=0, device="cpu")
    vn = _vecnormalize()
    vn.obs_rms.mean[2] = 3.0
    vn.obs_rms.var[2] = 1e-4  # |mean| / std = 300
    path = export_sb3(model, ENV, tmp_path / "ppo", vecnormalize=vn)
    b = load_bundle(path, "numpy")
    assert b._single is None and 3.0 / 1e-2 > MLPBundle.FOLD_LIMIT
    X = logged_obs[:500]
    ref, _ = model.predict(vn.normalize_obs(X), deterministic=True)
    single = np.stack([b.predict(x)[0] for x in X])
    assert float(np.max(np.abs(single - ref))) <= TOL


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["SAC", "TD3"])
def test_squashed_actors_match_predict(tmp_path, logged_obs, algo):
    model = getattr(sb3, algo)("MlpPolicy", _env(), policy_kwargs=dict(net_arch=[64, 64]), seed=0, device="cpu",
                               learning_starts=0, buffer_size=10)
    path = export_sb3(model, ENV, tmp_path / algo)
    _check_equal(model, path, logged_obs)
    assert json.loads((path / "metadata.json").read_text())["action"]["squash"] is True


def test_metadata_describes_the_env(tmp_path):
    import gymnasium as gym

    from cmd_env.envs.core import SENSOR_SPEC
    from cmd_env.envs.body_velocity import BodyVelocityTask

    model = sb3.PPO("MlpPolicy", _env(), seed=0, device="cpu")
    path = export_sb3(model, ENV, tmp_path / "m")
    meta = json.loads((path / "metadata.json").read_text())
    spec = list(SENSOR_SPEC) + list(BodyVelocityTask.obs_spec)
    assert meta["observation"]["names"] == [s[0] for s in spec]
    assert meta["observation"]["units"] == [s[1] for s in spec]
    env = gym.make(ENV)
    cfg = env.unwrapped.config
    assert meta["dt"] == cfg.dt and meta["env_id"] == ENV and meta["env_version"] == 0 and meta["task"] == "BodyVelocity"
    assert meta["constraint_spec"]["theta_p"] == cfg.constraints.theta_bar_p
    assert meta["constraint_spec"]["tau"] == env.unwrapped.core.tau_max
    assert meta["action"]["tau_max"] == env.unwrapped.core.params.tau_max
    assert meta["commit"] and meta["format"] == "cmd-bench-bundle/1"
    assert {"policy.onnx", "weights.npz", "metadata.json"} <= set(os.listdir(path))


def test_runtime_observation_equals_the_env_observation(tmp_path):
    """The runtime builds the observation the env gives for the same state and reference."""
    import gymnasium as gym

    model = sb3.PPO("MlpPolicy", _env(), seed=0, device="cpu")
    b = load_bundle(export_sb3(model, ENV, tmp_path / "m"))
    env = gym.make(ENV)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(20):
        obs, _, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, 4).astype(np.float32))
        if term or trunc:
            break
        np.testing.assert_allclose(b.observe(info["p"], info["v"], info["reference"]), obs, rtol=1e-6, atol=1e-6)


def test_controller_bundle_reproduces_the_controller(tmp_path):
    from baselines.backstepping import BodyVelocityController
    from baselines.config import load_gains
    from cmd_env.model import CMDParams, rk4_step

    b = load_bundle(export_controller("backstepping", "BodyVelocity", tmp_path / "bs", 0.005))
    par = CMDParams.paper()
    ref = (0.2, 0.3, 0.5)
    ctrl = BodyVelocityController(par, load_gains("body_velocity", {"dt": 0.005}), ref)
    p, v = np.array([0, 0, 0, 0.05]), np.zeros(4)
    ctrl.reset(np.r_[p, v])
    b.reset()
    assert b.layout == "env"
    for _ in range(200):
        tau_direct = np.asarray(ctrl.control(np.r_[p, v], ref))
        obs = b.observe(p, v, ref)
        assert obs.dtype == np.float32 and obs.shape == (11,)  # the env's observation, not the state
        tau_bundle = b.torque(b.predict(obs)[0])
        # the controller gets the float32 observation's values: equal to the direct law to round-off
        np.testing.assert_allclose(tau_bundle, tau_direct, rtol=0, atol=1e-4)
        p, v = rk4_step(p, v, tau_direct, par, 0.005, 2)
    assert abs(v[1] - 0.3) < 0.05  # and it tracks


def test_controller_bundle_sees_the_observation_the_harness_gives(tmp_path):
    """Robot route (``observe`` from the state, ``predict``, ``torque``) == harness route
    (``cmd-bench eval --entry bundle:DIR``: the env's own observation, normalised action x the
    env's torque limit), step by step along an env episode, to the last bit."""
    import gymnasium as gym

    from cmd_env.evaluation.entries import bundle_policy

    for kind, task in (("backstepping", "BodyVelocity"), ("backstepping", "Balance"), ("lqr", "Balance")):
        path = export_controller(kind, task, tmp_path / f"{kind}-{task}", 0.005)
        robot = load_bundle(path)
        env = gym.make(f"cmd_env/{task}-v0", dt=0.005)
        harness = bundle_policy(env, str(path))
        tau_lim = env.unwrapped.constraint_spec.bounds()["tau"]
        ref = (0.2, 0.3, 0.5) if task == "BodyVelocity" else (0.0, 0.0, 0.0)
        p, v = np.array([0.1, -0.2, 0.3, 0.05]), np.array([0.0, 0.1, 0.0, 0.0])
        options = {"p": p.tolist(), "v": v.tolist()}
        if task == "BodyVelocity":
            options["reference"] = [[0.0, *ref]]
        obs, _ = env.reset(seed=2, options=options)
        robot.reset()
        harness.reset()
        for k in range(100):
            o_robot = robot.observe(p, v, ref)
            np.testing.assert_array_equal(o_robot, obs)
            tau_robot = robot.torque(robot.predict(o_robot)[0])
            a, _ = harness.predict(obs)
            np.testing.assert_allclose(tau_robot, np.asarray(a, float) * tau_lim, rtol=1e-12, atol=1e-12)
            obs, _, term, trunc, info = env.step(np.asarray(a, np.float32))
            p, v = info["p"], info["v"]
            assert not term
        env.close()


def test_unsupported_exports_raise_typed_errors(tmp_path):
    import gymnasium as gym

    env_u = gym.make(ENV, action_mode="u")
    model = sb3.PPO("MlpPolicy", env_u, seed=0, device="cpu")
    with pytest.raises(ExportError, match="action_mode"):
        export_sb3(model, ENV, tmp_path / "u", env_kwargs={"action_mode": "u"})
    model = sb3.PPO("MlpPolicy", _env(), seed=0, device="cpu")
    with pytest.raises(ExportError, match="observation shape"):
        export_sb3(model, "cmd_env/Balance-v0", tmp_path / "b")
    with pytest.raises(BundleError, match="not a bundle"):
        load_bundle(tmp_path / "nothing")


def test_cli_export_lqr_bundle_checks_its_gain_and_a_user_error(tmp_path, capsys):
    from cmd_env.cli import main

    path = tmp_path / "l"
    assert main(["export", "controller", "--controller", "lqr", "--dt", "0.005", "--out", str(path)]) == 0
    meta = json.loads((path / "metadata.json").read_text())
    assert meta["kind"] == "lqr"
    b = load_bundle(path)
    np.testing.assert_allclose(b.controller.K, meta["controller"]["K"])
    meta["controller"]["K"][0][0] += 1.0  # an edited gain no longer matches the recomputed one
    (path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="LQR gain"):
        load_bundle(path)
    capsys.readouterr()
    assert main(["export", "controller", "--controller", "lqr", "--task", "Position", "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err
    assert "task" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_export_run_refuses_a_run_evaluated_behind_the_safety_layer(tmp_path):
    """A bundle runs the bare network: for a run whose entry is network + layer it would not be the
    evaluated entry, so export_run refuses it (the checked-in artifacts: one with, one without)."""
    from agents.export import export_run
    from cmd_env import repo_root

    arts = repo_root() / "results" / "agents"
    with pytest.raises(ExportError, match="safety layer"):
        export_run(arts / "ppo-proj-m0.25-t0.25" / "Position-v0" / "seed0", tmp_path / "b1")
    assert not (tmp_path / "b1").exists()
    out = export_run(arts / "ppo" / "Position-v0" / "seed0", tmp_path / "b2")
    assert (out / "metadata.json").is_file()
