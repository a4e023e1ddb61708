"""``cmd-bench envs``: list the registered env IDs, describe one, or smoke-run / record it.

    cmd-bench envs list
    cmd-bench envs info cmd_env/BodyVelocity-v0
    cmd-bench envs run cmd_env/Trajectory-v0 --steps 500 --seed 0 [--backend mujoco]
                       [--action-mode w] [--record out.mp4]

``run`` drives the env with uniformly random actions and prints the episode returns, the
constraint-violation rates and the steps/s.
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="cmd-bench envs", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="the registered IDs")
    pi = sub.add_parser("info", help="observation table, action space and defaults of an ID")
    pi.add_argument("env_id")
    pr = sub.add_parser("run", help="random-action rollout (optionally recorded to mp4)")
    pr.add_argument("env_id")
    pr.add_argument("--steps", type=int, default=500)
    pr.add_argument("--seed", type=int, default=0)
    pr.add_argument("--backend", default=None, choices=["analytic", "mujoco"])
    pr.add_argument("--action-mode", default=None, choices=["torque", "u", "w"])
    pr.add_argument("--record", default=None, help="write an mp4 of the rollout here")
    args = ap.parse_args(argv)

    import dataclasses

    import gymnasium as gym
    import numpy as np

    import cmd_env.envs as E
    from cmd_env.envs.registration import TASKS

    if args.cmd == "list":
        for eid in E.env_ids("all"):
            spec = gym.spec(eid)
            vec = " (batched: make_vec)" if spec.vector_entry_point else ""
            print(f"{eid:38s} max_episode_steps={spec.max_episode_steps}{vec}")
        return 0
    if args.cmd == "info":
        spec = gym.spec(args.env_id)
        task = TASKS[spec.name.split("-")[0]]
        env = gym.make(args.env_id)
        print(f"{args.env_id}: {task.name}, backend={env.unwrapped.config.backend}")
        print(f"action space: {env.action_space} ({env.unwrapped.config.action_mode} mode)")
        print(E.observation_table(task, fmt="md"))
        cfg = dataclasses.asdict(env.unwrapped.config)
        for k in ("dt", "substeps", "constraints", "reward", "task"):
            print(f"{k}: {cfg[k]}")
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
    returns, ret, viol, n_ep = [], 0.0, {}, 0
    t0 = time.perf_counter()
    for _ in range(args.steps):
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
    dt = time.perf_counter() - t0
    if writer is not None:
        writer.close()
    returns.append(ret)
    print(f"{args.steps} steps in {dt:.2f} s ({args.steps / dt:.0f} steps/s), {n_ep} finished episodes")
    print(f"episode returns: {np.round(returns, 2).tolist()}")
    print("violation rate per step: " + ", ".join(f"{k} {v / args.steps:.3f}" for k, v in viol.items()))
    if args.record:
        print(f"wrote {args.record}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
