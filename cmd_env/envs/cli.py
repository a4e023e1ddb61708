"""``cmd-bench envs``: list the registered env IDs, describe one, or smoke-run / record it.

    cmd-bench envs list
    cmd-bench envs info cmd_env/BodyVelocity-v0
    cmd-bench envs run cmd_env/Trajectory-v0 --steps 500 --seed 0 [--backend mujoco]
                       [--action-mode w] [--record out.mp4]

``run`` drives the env with uniformly random actions and prints the episode returns, the
constraint-violation rates and the steps/s (progress lines on stderr while it runs).

An ID that is not registered is one line on stderr with the closest registered ID (also when the
``cmd_env/`` namespace is left out) and exit code 2; ``--steps`` must be an integer in
``[1, MAX_STEPS]``.
"""

from __future__ import annotations

import argparse
import difflib
import sys
import time

from cmd_env.cli import ArgumentParser

#: the most steps ``envs run`` accepts (a smoke run; ~1e5 steps/s without recording)
MAX_STEPS = 10_000_000
EXIT_USAGE = 2


def _int_in(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            val = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= val <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: allowed {lo} to {hi}")
        return val

    return parse


def closest_id(env_id: str, ids: list[str]) -> str | None:
    """The registered ID closest to ``env_id`` (difflib), also matching without the namespace."""
    if not ids:
        return None
    bare = {i.split("/", 1)[-1]: i for i in ids}
    key = env_id.split("/", 1)[-1]
    if key in bare:  # right name, missing or wrong namespace
        return bare[key]
    lower = {b.lower(): i for b, i in bare.items()}
    m = difflib.get_close_matches(key.lower(), list(lower), n=1, cutoff=0.7)
    return lower[m[0]] if m else None


def _unknown(env_id: str, ids: list[str]) -> int:
    close = closest_id(env_id, ids)
    hint = f"; did you mean {close}?" if close else ""
    print(f"cmd-bench envs: unknown env ID {env_id!r}{hint} (`cmd-bench envs list` lists all "
          f"{len(ids)})", file=sys.stderr)
    return EXIT_USAGE


def main(argv=None) -> int:
    ap = ArgumentParser(prog="cmd-bench envs", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="the registered IDs")
    pi = sub.add_parser("info", help="observation table, action space and defaults of an ID")
    pi.add_argument("env_id")
    pr = sub.add_parser("run", help="random-action rollout (optionally recorded to mp4)")
    pr.add_argument("env_id")
    pr.add_argument("--steps", type=_int_in(1, MAX_STEPS), default=500,
                    help=f"env steps, 1 to {MAX_STEPS:,} (default 500)")
    pr.add_argument("--seed", type=_int_in(0, 2**32 - 1), default=0)
    pr.add_argument("--backend", default=None, choices=["analytic", "mujoco"])
    pr.add_argument("--action-mode", default=None, choices=["torque", "u", "w"])
    pr.add_argument("--record", default=None, help="write an mp4 of the rollout here")
    args = ap.parse_args(argv)
    if getattr(args, "record", None) and not args.record.lower().endswith(".mp4"):
        pr.error(f"--record {args.record}: allowed a file path ending in .mp4")

    import dataclasses

    import gymnasium as gym
    import numpy as np

    import cmd_env.envs as E
    from cmd_env.envs.registration import TASKS

    ids = list(E.env_ids("all"))
    if args.cmd == "list":
        from cmd_env.envs.config import make_config

        for eid in ids:
            spec = gym.spec(eid)
            cfg = make_config(TASKS[spec.name.split("-")[0]], {})  # the task's defaults (episode length, dt)
            vec = " (batched: make_vec)" if spec.vector_entry_point else ""
            print(f"{eid:38s} episode {cfg.episode_seconds:g} s = {cfg.max_episode_steps} steps at dt = "
                  f"{cfg.dt:g} s{vec}")
        return 0
    if args.env_id not in ids:
        return _unknown(args.env_id, ids)
    spec = gym.spec(args.env_id)
    print(f"envs: building {args.env_id} (the first env after an install or a code change "
          "compiles its kernels, ~30-60 s) ...", file=sys.stderr, flush=True)
    if args.cmd == "info":
        task = TASKS[spec.name.split("-")[0]]
        env = gym.make(args.env_id)
        print(f"{args.env_id}: {task.name}, backend={env.unwrapped.config.backend}")
        print(f"action space: {env.action_space} ({env.unwrapped.config.action_mode} mode)")
        print(E.observation_table(task, fmt="md"))
        cfg = dataclasses.asdict(env.unwrapped.config)
        for k in ("dt", "substeps", "constraints", "reward", "task"):
            print(f"{k}: {cfg[k]}")
        env.close()
        return 0
    kw = {}
    if args.backend:
        kw["backend"] = args.backend
    if args.action_mode:
        kw["action_mode"] = args.action_mode
    if args.record:
        kw["render_mode"] = "rgb_array"
    env = gym.make(args.env_id, **kw)
    env.action_space.seed(args.seed)
    env.reset(seed=args.seed)
    writer = None
    if args.record:
        import imageio.v2 as imageio

        writer = imageio.get_writer(args.record, fps=env.metadata["render_fps"], macro_block_size=8)
    from cmd_env.cli import Progress

    prog = Progress(f"envs run {args.env_id}", args.steps, unit="steps", every=3.0)
    returns, ret, viol, n_ep = [], 0.0, {}, 0
    t0 = time.perf_counter()
    try:
        for i in range(args.steps):
            _, r, term, trunc, info = env.step(env.action_space.sample())
            ret += r
            for k, v in info["violations"].items():
                viol[k] = viol.get(k, 0) + int(v)
            if writer is not None:
                writer.append_data(env.render())
            if term or trunc:
                returns.append(ret)
                ret, n_ep = 0.0, n_ep + 1
                env.reset()
            if i % 256 == 0:
                prog.update(i)
    finally:
        if writer is not None:
            writer.close()
        env.close()
    dt = time.perf_counter() - t0
    prog.close()
    returns.append(ret)
    print(f"{args.steps} steps in {dt:.2f} s ({args.steps / dt:.0f} steps/s), {n_ep} finished episodes")
    print(f"episode returns: {np.round(returns, 2).tolist()}")
    print("violation rate per step: " + ", ".join(f"{k} {v / args.steps:.3f}" for k, v in viol.items()))
    if args.record:
        print(f"wrote {args.record}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
