"""cmd-bench sweep: process pool (and Ray) over algorithms x tasks x seeds."""

from __future__ import annotations

import json

import pytest

from agents.sweep import make_jobs, run_job, sweep

ENV_ID = "cmd_env/BodyVelocity-v0"


def _jobs(tmp_path, tiny_conf, seeds, algos=("ppo",)):
    conf = tiny_conf("ppo", n_timesteps=128, n_envs=2, n_steps=64, batch_size=64)
    jobs = make_jobs(list(algos), [ENV_ID], seeds, tmp_path / "sw", config_dir=str(tmp_path),
                     extra={"eval_episodes": 1, "tensorboard": False})
    assert all(j["conf_file"] == conf for j in jobs if j["algo"] == "ppo")
    return jobs


def test_jobs_are_the_product_with_one_directory_each(tmp_path):
    jobs = make_jobs(["ppo", "sac"], [ENV_ID, "cmd_env/Position-v0"], [0, 1, 2], tmp_path)
    assert len(jobs) == 12
    assert len({j["run_dir"] for j in jobs}) == 12
    assert jobs[0]["run_dir"] == str(tmp_path / "ppo" / "BodyVelocity-v0" / "seed0")


def test_a_failing_job_is_recorded_not_raised(tmp_path):
    row = run_job({"algo": "ppo", "env_id": ENV_ID, "seed": 0, "run_dir": str(tmp_path / "x"),
                   "conf_file": str(tmp_path / "missing.yml"), "timesteps": 10})
    assert row["status"] == "failed" and "conf_file" in row["error"]


@pytest.mark.slow
def test_local_pool_sweep_then_rerun_skips(tmp_path, tiny_conf):
    jobs = _jobs(tmp_path, tiny_conf, [0, 1])
    jobs.append(dict(jobs[0], seed=5, run_dir=str(tmp_path / "bad"), conf_file=str(tmp_path / "nope.yml")))
    rows = sweep(jobs, tmp_path / "sw", workers=2)
    assert [r["status"] for r in rows] == ["trained", "trained", "failed"]
    assert all(r["timesteps"] == 128 for r in rows[:2])
    saved = json.loads((tmp_path / "sw" / "sweep.json").read_text())
    assert saved["jobs"] == json.loads(json.dumps(rows))
    rows2 = sweep(jobs[:2], tmp_path / "sw", workers=1)
    assert [r["status"] for r in rows2] == ["skipped (finished)"] * 2
    assert [r["mean_return"] for r in rows2] == [r["mean_return"] for r in rows[:2]]


@pytest.mark.slow
def test_ray_backend_runs_the_same_jobs(tmp_path, tiny_conf):
    pytest.importorskip("ray", reason="pip install 'cmd-bench[ray]'")
    jobs = _jobs(tmp_path, tiny_conf, [0])
    rows = sweep(jobs, tmp_path / "sw", workers=1, backend="ray")
    assert [r["status"] for r in rows] == ["trained"] and rows[0]["timesteps"] == 128
    local = run_job(dict(jobs[0], run_dir=str(tmp_path / "local")))
    assert local["mean_return"] == rows[0]["mean_return"]  # same job, same seed -> same result


def test_layer_margins_without_the_layer_are_refused(capsys):
    from agents.sweep import main

    rc = main(["--algos", "ppo", "--envs", "cmd_env/BodyVelocity-v0", "--seeds", "0", "--safety-margin", "0.25"])
    assert rc != 0 and "--safety-margin" in capsys.readouterr().err
