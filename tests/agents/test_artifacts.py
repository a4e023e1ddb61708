"""Artifacts (results/agents/...) and multi-run agent entries: the seeds of one configuration are
one leaderboard entry with runs = number of seeds, each run scored exactly as on its own."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from cmd_env.errors import ParameterError

ENV_ID = "cmd_env/BodyVelocity-v0"


def _train(tmp_path, tiny_conf, seed, root="runs", export=None, **over):
    from agents.train import TrainConfig, train

    conf = tiny_conf("ppo", n_timesteps=256, n_envs=2, n_steps=64, batch_size=64, **over)
    run = tmp_path / root / f"seed{seed}"
    train(TrainConfig(algo="ppo", env_id=ENV_ID, seed=seed, conf_file=conf, run_dir=str(run), progress=False,
                      tensorboard=False, eval_episodes=1, checkpoint_freq=64, export=export))
    return run


def test_export_copies_the_model_and_normaliser_only_and_loads_the_same_policy(tmp_path, tiny_conf):
    from agents.artifact import FILES, export_artifact
    from agents.policy import load_policy

    art = tmp_path / "art" / "seed0"
    run = _train(tmp_path, tiny_conf, 0, export=str(art))  # train --export
    assert (run / "checkpoints").is_dir()  # the run keeps its checkpoints ...
    files = sorted(p.relative_to(art).as_posix() for p in art.rglob("*") if p.is_file())
    assert files == sorted(FILES)  # ... the artifact holds only these
    assert sum((art / f).stat().st_size for f in files) < 1_000_000
    obs = np.random.default_rng(0).uniform(-0.5, 0.5, (5, 11)).astype(np.float32)
    a_run, _ = load_policy(run).predict(obs)
    a_art, _ = load_policy(art).predict(obs)
    np.testing.assert_array_equal(a_run, a_art)
    with pytest.raises(ParameterError, match="artifact size"):
        export_artifact(run, tmp_path / "too-big", max_bytes=1000)
    assert not (tmp_path / "too-big").exists()
    with pytest.raises(ParameterError, match="finished"):
        export_artifact(tmp_path / "nothing", tmp_path / "x")


def test_a_directory_of_seeds_is_one_entry_whose_runs_score_as_each_seed_alone(tmp_path, tiny_conf):
    from cmd_env.evaluation.entries import agent_entry
    from cmd_env.evaluation.leaderboard import load_result
    from cmd_env.evaluation.runner import evaluate
    from cmd_env.evaluation.suites import load

    for seed in (0, 1):
        _train(tmp_path, tiny_conf, seed, root="agents/ppo/BodyVelocity-v0")
    entry = agent_entry(str(tmp_path / "agents/ppo/BodyVelocity-v0"))
    assert entry.name == "ppo" and entry.n_runs == 2 and entry.args["task"] == "BodyVelocity"
    suite = load("smoke")
    res = evaluate(entry, suite, "BodyVelocity", out_dir=tmp_path / "res", progress=False)
    assert [(r["run"], r["id"]) for r in res["scenarios"]] == [(0, "step"), (1, "step")]
    lb = load_result(tmp_path / "res" / "ppo--smoke--BodyVelocity--analytic" / "result.json")
    assert lb.runs == 2 and lb.metrics["tracking_score"].shape == (2, 1)
    for seed in (0, 1):  # second route: each seed evaluated as a single-run entry
        alone = evaluate(agent_entry(str(tmp_path / f"agents/ppo/BodyVelocity-v0/seed{seed}")), suite,
                         "BodyVelocity", progress=False)
        assert res["scenarios"][seed]["metrics"] == alone["scenarios"][0]["metrics"]
    # the two seeds really are different policies (so the test can tell the runs apart)
    assert res["scenarios"][0]["metrics"] != res["scenarios"][1]["metrics"]
    with pytest.raises(ParameterError, match="BodyVelocity"):  # an agent on another task's env
        evaluate(entry, suite, "Position", progress=False)


def test_runs_of_one_entry_must_share_their_configuration(tmp_path, tiny_conf):
    from cmd_env.evaluation.entries import agent_entry

    _train(tmp_path, tiny_conf, 0, root="mixed")
    other = _train(tmp_path, tiny_conf, 1, root="mixed")
    cfg = yaml.safe_load((other / "config.yml").read_text())
    cfg["residual"] = "backstepping"
    (other / "config.yml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ParameterError, match="residual"):
        agent_entry(str(tmp_path / "mixed"))
    with pytest.raises(ParameterError, match="run directory"):
        agent_entry(str(tmp_path))


def test_entry_names_are_the_run_tags():
    from agents.sweep import make_jobs
    from agents.train import run_tag

    assert run_tag("ppo") == "ppo"
    assert run_tag("ppo", "backstepping") == "ppo-res-backstepping"
    assert run_tag("ppo", None, True) == "ppo-lag"
    jobs = make_jobs(["ppo"], [ENV_ID], [2], "out", extra={"residual": "backstepping"}, export="results/agents")
    assert jobs[0]["run_dir"].endswith("out/ppo-res-backstepping/BodyVelocity-v0/seed2")
    assert jobs[0]["export"].endswith("results/agents/ppo-res-backstepping/BodyVelocity-v0/seed2")
    lag = make_jobs(["ppo"], [ENV_ID], [0], "out", extra={"cost_budget": 1.0})
    assert "/ppo-lag/" in lag[0]["run_dir"] and lag[0]["cost_budget"] == 1.0


def test_cli_eval_of_an_artifact_directory(tmp_path, tiny_conf, capsys):
    from cmd_env.evaluation.cli import main

    for seed in (0, 1):
        _train(tmp_path, tiny_conf, seed, root="agents/ppo/BodyVelocity-v0")
    assert main(["--entry", f"agent:{tmp_path / 'agents/ppo/BodyVelocity-v0'}", "--suite", "smoke",
                 "--out", str(tmp_path / "res"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "ppo (2 runs)" in out and "BodyVelocity" in out and "Position" not in out  # its own task only
    doc = json.loads((tmp_path / "res" / "ppo--smoke--BodyVelocity--analytic" / "result.json").read_text())
    assert len(doc["entry"]["runs"]) == 2
