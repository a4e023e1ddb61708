"""cmd-bench train: seeded reproducibility, resume (in process and after SIGKILL), CLI errors, rl-zoo."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.train import TrainConfig, main, train

ENV_ID = "cmd_env/BodyVelocity-v0"
ROOT = Path(__file__).resolve().parents[2]


def _weights(run_dir, which="final"):
    import torch

    from agents.policy import load_policy

    pol = load_policy(run_dir, which)
    return {k: v.clone() for k, v in pol.model.policy.state_dict().items()}, pol


def _cfg(tmp_path, name, conf, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tensorboard", False)
    kw.setdefault("eval_episodes", 2)
    return TrainConfig(env_id=ENV_ID, conf_file=conf, run_dir=str(tmp_path / name), **kw)


@pytest.mark.parametrize("algo", ["ppo", pytest.param("sac", marks=pytest.mark.slow)])
def test_same_seed_same_weights_and_evaluation(tmp_path, tiny_conf, algo):
    conf = tiny_conf(algo)
    s1 = train(_cfg(tmp_path, "a", conf, algo=algo, seed=3))
    s2 = train(_cfg(tmp_path, "b", conf, algo=algo, seed=3))
    s3 = train(_cfg(tmp_path, "c", conf, algo=algo, seed=4))
    w1, _ = _weights(tmp_path / "a")
    w2, _ = _weights(tmp_path / "b")
    w3, _ = _weights(tmp_path / "c")
    assert all(np.array_equal(w1[k].numpy(), w2[k].numpy()) for k in w1)
    assert not all(np.array_equal(w1[k].numpy(), w3[k].numpy()) for k in w1)  # the seed matters
    assert s1["eval"] == s2["eval"]
    assert s1["timesteps"] >= s1["target_timesteps"]
    run_cfg = yaml.safe_load((tmp_path / "a" / "config.yml").read_text())
    assert run_cfg["seed"] == 3 and run_cfg["algo"] == algo and run_cfg["commit"]
    assert run_cfg["hyperparams"] == yaml.safe_load(Path(conf).read_text())[ENV_ID]
    assert (tmp_path / "a" / "eval.json").is_file()


def test_off_policy_resume_restores_the_replay_buffer(tmp_path, tiny_conf):
    conf = tiny_conf("sac")
    run = tmp_path / "r"
    train(_cfg(tmp_path, "r", conf, algo="sac", seed=0, timesteps=200, checkpoint_freq=60, eval_episodes=0))
    from agents.checkpoint import checkpoint_timesteps, checkpoints

    # 2 envs: 2 steps per call; a checkpoint once >= 60 steps since the last: 62, 122, 182 (keep 2)
    assert [checkpoint_timesteps(c) for c in checkpoints(run)] == [122, 182]
    assert checkpoint_timesteps(run / "final") == 200
    s = train(_cfg(tmp_path, "r", None, algo="sac", seed=0, timesteps=260, resume=True, eval_episodes=0))
    assert s["resumed_from_timesteps"] == 200 and s["timesteps"] == 260  # from final, the newest
    from agents.hyperparams import algo_class

    model = algo_class("sac").load(run / "final" / "model.zip")
    model.load_replay_buffer(run / "final" / "replay_buffer.pkl")
    # 2 envs: each call adds one row of 2 transitions -> 260 steps = 130 rows, continued
    assert model.replay_buffer.pos == 130 and model.num_timesteps == 260
    assert yaml.safe_load((run / "config.yml").read_text())["resumes"][0]["timesteps_done"] == 200


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["--algo", "ppo", "--env", "cmd_env/BodyVelocty-v0", "--run-dir", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "BodyVelocity" in err
    assert main(["--algo", "ppo", "--env", ENV_ID, "--run-dir", str(tmp_path / "y"), "--resume"]) == 2
    assert "run directory" in capsys.readouterr().err
    import importlib.util

    if importlib.util.find_spec("cmd_env.evaluation") is None:  # until the evaluation package lands
        assert main(["--algo", "ppo", "--env", ENV_ID, "--run-dir", str(tmp_path / "w"), "--residual", "lqr"]) == 2
        assert "cmd_env.evaluation" in capsys.readouterr().err
        assert not (tmp_path / "w").exists()  # nothing written


def test_existing_run_needs_resume(tmp_path, tiny_conf, capsys):
    conf = tiny_conf("ppo", n_timesteps=256)
    argv = ["--algo", "ppo", "--env", ENV_ID, "--config", conf, "--run-dir", str(tmp_path / "z"),
            "--no-progress", "--no-tensorboard", "--eval-episodes", "0"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(argv) == 2
    assert "--resume" in capsys.readouterr().err


def _cli(*args, **kw):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "cmd_env.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


@pytest.mark.slow
def test_sigkill_then_resume_reaches_the_target(tmp_path, tiny_conf):
    """Acceptance: train in a subprocess, SIGKILL it after its first checkpoint, --resume, finish."""
    conf = tiny_conf("ppo", n_timesteps=8192, n_envs=8, n_steps=64)  # 512 steps per rollout
    run = tmp_path / "k"
    args = ["train", "--algo", "ppo", "--env", ENV_ID, "--config", conf, "--run-dir", str(run), "--seed", "1",
            "--checkpoint-freq", "1024", "--eval-episodes", "1"]
    proc = _cli(*args)
    deadline = time.monotonic() + 300
    while not list((run / "checkpoints").glob("step_*/meta.json")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read()
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    from agents.checkpoint import checkpoint_timesteps, latest_checkpoint

    done = checkpoint_timesteps(latest_checkpoint(run))
    assert 1024 <= done < 8192 and not (run / "final").exists()
    res = _cli("train", "--algo", "ppo", "--env", ENV_ID, "--run-dir", str(run), "--resume")
    out, _ = res.communicate(timeout=600)
    assert res.returncode == 0, out
    summary = yaml.safe_load((run / "summary.json").read_text())
    assert summary["resumed_from_timesteps"] == done
    assert summary["timesteps"] >= 8192
    from agents.hyperparams import algo_class

    assert algo_class("ppo").load(run / "final" / "model.zip").num_timesteps == summary["timesteps"]
    assert (run / "eval.json").is_file() and list((run / "tb").glob("run_1/events.*"))
    assert len(list((run / "checkpoints").glob("step_*"))) <= 2  # --keep-checkpoints 2


@pytest.mark.slow
def test_rl_zoo_trains_on_the_same_file(tmp_path):
    """rl_zoo3.train reads configs/agents/ppo.yml (with --gym-packages cmd_env.envs: importing
    plain cmd_env does not register the IDs yet) and saves the same hyperparameters we read."""
    from agents.hyperparams import load_hyperparams

    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages",
           "cmd_env.envs", "--conf-file", "configs/agents/ppo.yml", "-n", "128", "--hyperparams", "n_envs:2",
           "n_steps:64", "--log-folder", str(tmp_path), "--eval-freq", "-1", "--seed", "1"]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    saved = list(tmp_path.glob("ppo/*/*/config.yml"))
    assert len(saved) == 1 and list(tmp_path.glob("ppo/*/*.zip"))
    zoo = dict(yaml.load(saved[0].read_text(), Loader=yaml.UnsafeLoader))
    ours = load_hyperparams("ppo", ENV_ID)
    ours.update(n_envs=2, n_steps=64)
    assert zoo == ours
