"""``cmd-bench sweep``: train algorithms x tasks x seeds, on a local process pool or on Ray.

::

    cmd-bench sweep --algos ppo sac --envs cmd_env/BodyVelocity-v0 cmd_env/Position-v0 \\
                    --seeds 0 1 2 [--timesteps N] [--n-envs N] [--config-dir configs/agents] \\
                    [--out runs/sweep] [--workers 2] [--backend local|ray] [--ray-address ADDR] \\
                    [--residual backstepping|lqr] [--cost-budget D] [--safety project [--safety-margin M] [--safety-torque-margin M]] [--export results/agents]

Each job is one :func:`agents.train.train` run in its own directory
``<out>/<run tag>/<Task-vN>/seed<N>`` (tag: ``ppo``, ``ppo-res-backstepping``, ``ppo-lag``;
``ppo-w`` when the config's ``env_kwargs`` select ``action_mode: w``). A
job whose run is finished is skipped; one with a run directory but no final model is resumed (``--resume``), so re-running an interrupted sweep
finishes it. A failing job is recorded with its error and does not stop the others. The sweep
writes ``<out>/sweep.json`` (one row per job: status, timesteps, quick-evaluation figures) when
all jobs have ended; the exit code is 1 if any job failed.

Backends: ``local`` (default) -- a ``concurrent.futures.ProcessPoolExecutor`` of ``--workers``
processes (spawned, each limited to one torch thread); ``ray`` -- the same job function as a Ray
task per job (``pip install 'cmd-bench[ray]'``), on the cluster at ``--ray-address`` (default: a
local Ray instance started for the sweep, ``--workers`` CPUs). Ray's ``local_mode`` was removed
in Ray 2.x (2.61 refuses it), so the test runs a real local Ray instance.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

from cmd_env.errors import CMDError, MissingDependencyError, ParameterError


def make_jobs(algos, env_ids, seeds, out, timesteps=None, n_envs=None, config_dir=None, extra=None,
              export=None) -> list[dict]:
    """The job list (plain dicts, picklable), one per (algo, env ID, seed), in
    ``<out>/<run tag>/<Task-vN>/seed<N>`` (the tag names the residual base and the Lagrangian
    penalty from ``extra``, :func:`agents.train.run_tag`); with ``export``, each job's artifact
    goes to ``<export>/<run tag>/<Task-vN>/seed<N>``."""
    from agents.hyperparams import load_hyperparams
    from agents.train import env_dir_name, run_tag

    extra = dict(extra or {})
    jobs = []
    for algo, env_id, seed in itertools.product(algos, env_ids, seeds):
        conf = None if config_dir is None else str(Path(config_dir) / f"{algo}.yml")
        try:
            mode = (load_hyperparams(algo, env_id, conf).get("env_kwargs") or {}).get("action_mode")
        except ParameterError:  # an unreadable config: the job fails with this error when it runs (run_job)
            mode = None
        rel = Path(run_tag(algo, extra.get("residual"), extra.get("cost_budget") is not None, mode,
                       extra.get("safety"), extra.get("safety_margin"), extra.get("safety_torque_margin"))) / env_dir_name(
            env_id) / f"seed{int(seed)}"
        job = {"algo": algo, "env_id": env_id, "seed": int(seed), "timesteps": timesteps, "n_envs": n_envs,
               "run_dir": str(Path(out) / rel), "conf_file": conf}
        job.update(extra)
        if export is not None:
            job["export"] = str(Path(export) / rel)
        jobs.append(job)
    return jobs


def run_job(job: dict) -> dict:
    """Run (or resume, or skip) one job; never raises: errors are returned in the row."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
        from agents.checkpoint import read_run_config
        from agents.train import TrainConfig, train

        run_dir = Path(job["run_dir"])
        row = {k: job[k] for k in ("algo", "env_id", "seed", "run_dir")}
        summary_path = run_dir / "summary.json"
        if summary_path.is_file():
            import json

            summary = json.loads(summary_path.read_text())
            target = job.get("timesteps") or read_run_config(run_dir)["timesteps"]
            if summary.get("timesteps", 0) >= target:
                if job.get("export"):
                    from agents.artifact import export_artifact

                    export_artifact(run_dir, job["export"])
                return dict(row, status="skipped (finished)", **_figures(summary))
        resume = (run_dir / "config.yml").is_file()
        kwargs = {k: v for k, v in job.items() if k in TrainConfig.__dataclass_fields__}
        kwargs.update(progress=False, resume=resume)
        summary = train(TrainConfig(**kwargs))
        return dict(row, status="resumed" if resume else "trained", **_figures(summary))
    except Exception as exc:  # noqa: BLE001 - one job's failure must not end the sweep
        return {k: job.get(k) for k in ("algo", "env_id", "seed", "run_dir")} | {
            "status": "failed", "error": f"{type(exc).__name__}: {exc}"}


def _figures(summary: dict) -> dict:
    out = {"timesteps": summary.get("timesteps")}
    out.update(summary.get("eval") or {})
    return out


def run_local(jobs: list[dict], workers: int, progress=None) -> list[dict]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    rows = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            i = futures[fut]
            rows[i] = fut.result()
            if progress:
                progress(rows[i])
    return rows


def run_ray(jobs: list[dict], workers: int, address: str | None = None, progress=None) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise MissingDependencyError("ray", extra="ray", purpose="cmd-bench sweep --backend ray") from None
    started = False
    if not ray.is_initialized():
        from cmd_env import repo_root

        runtime_env = {"env_vars": {"OMP_NUM_THREADS": "1", "PYTHONPATH": str(repo_root())}}
        if address:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=runtime_env, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_job)
        refs = {task.remote(job): i for i, job in enumerate(jobs)}
        rows = [None] * len(jobs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            i = refs[done[0]]
            rows[i] = ray.get(done[0])
            if progress:
                progress(rows[i])
        return rows
    finally:
        if started:
            ray.shutdown()


def sweep(jobs: list[dict], out: str | Path, workers: int = 2, backend: str = "local", ray_address=None,
          progress=None) -> list[dict]:
    """Run the jobs on ``backend``; writes ``<out>/sweep.json``; returns the rows."""
    from agents.checkpoint import write_json

    if backend not in ("local", "ray"):
        raise ParameterError("backend", backend, "'local' or 'ray'")
    if workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")
    if backend == "local":
        rows = run_local(jobs, workers, progress)
    else:
        rows = run_ray(jobs, workers, ray_address, progress)
    write_json(Path(out) / "sweep.json", {"backend": backend, "jobs": rows})
    return rows


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cmd-bench sweep", description="Train algorithms x env IDs x seeds.")
    p.add_argument("--algos", nargs="+", required=True)
    p.add_argument("--envs", nargs="+", required=True, help="env IDs")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--timesteps", type=int, default=None, help="override n_timesteps of every job")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--config-dir", default=None, help="directory of <algo>.yml files (default configs/agents)")
    p.add_argument("--out", default=None, help="sweep directory (default runs/sweep)")
    p.add_argument("--workers", type=int, default=2, help="parallel jobs (processes or Ray CPUs)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", default=None, help="address of an existing Ray cluster")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--checkpoint-freq", type=int, default=10_000)
    p.add_argument("--residual", choices=("backstepping", "lqr"), default=None,
                   help="train residuals on this base controller (every job)")
    p.add_argument("--residual-scale", type=float, default=0.3)
    p.add_argument("--cost-budget", type=float, default=None, help="Lagrangian penalty with this episode cost budget")
    p.add_argument("--lagrangian-lr", type=float, default=0.05)
    p.add_argument("--lambda-max", type=float, default=None)
    p.add_argument("--safety", choices=("project",), default=None,
                   help="train with the projection safety layer in the loop (every job; tag -proj)")
    p.add_argument("--safety-margin", type=float, default=0.999,
                   help="with --safety: the layer's lean / acceleration bounds are this factor in (0, 1] x the spec's")
    p.add_argument("--safety-torque-margin", type=float, default=1.0,
                   help="with --safety: the layer's torque box is this factor in (0, 1] x the torque limit")
    p.add_argument("--export", default=None, metavar="ROOT",
                   help="copy each finished job's artifact to ROOT/<run tag>/<Task-vN>/seed<N> (e.g. results/agents)")
    return p


def main(argv=None) -> int:
    import gymnasium

    args = build_parser().parse_args(argv)
    from agents.hyperparams import algo_class
    from agents.vec import _spec
    from cmd_env import repo_root

    try:
        for algo in args.algos:
            algo_class(algo)
        for env_id in args.envs:
            _spec(env_id)
        out = Path(args.out) if args.out else repo_root() / "runs" / "sweep"
        extra = {"eval_episodes": args.eval_episodes, "checkpoint_freq": args.checkpoint_freq}
        if args.residual is not None:
            extra.update(residual=args.residual, residual_scale=args.residual_scale)
        if args.safety is not None:
            extra.update(safety=args.safety, safety_margin=args.safety_margin,
                         safety_torque_margin=args.safety_torque_margin)
        elif (args.safety_margin, args.safety_torque_margin) != (0.999, 1.0):
            raise ParameterError("--safety-margin / --safety-torque-margin", (args.safety_margin,
                                 args.safety_torque_margin), "their defaults (0.999, 1) without --safety project")
        if args.cost_budget is not None:
            extra.update(cost_budget=args.cost_budget, lagrangian_lr=args.lagrangian_lr, lambda_max=args.lambda_max)
        jobs = make_jobs(args.algos, args.envs, args.seeds, out, args.timesteps, args.n_envs, args.config_dir,
                         extra=extra, export=args.export)
        total = len(jobs)
        count = [0]

        def progress(row):
            count[0] += 1
            figs = f" return {row['mean_return']:.2f}" if "mean_return" in row else ""
            err = f" ({row['error']})" if row.get("error") else ""
            print(f"[{count[0]}/{total}] {row['algo']} {row['env_id']} seed {row['seed']}: {row['status']}"
                  f"{figs}{err}", flush=True)

        print(f"sweep: {total} jobs on {args.backend} ({args.workers} workers) -> {out}", flush=True)
        rows = sweep(jobs, out, args.workers, args.backend, args.ray_address, progress)
    except (CMDError, gymnasium.error.Error) as exc:
        print(f"cmd-bench sweep: error: {exc}", file=sys.stderr)
        return 2
    failed = [r for r in rows if r["status"] == "failed"]
    print(f"sweep: {total - len(failed)}/{total} jobs done; results in {out / 'sweep.json'}")
    return 1 if failed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
