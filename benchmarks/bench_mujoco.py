"""Benchmark: mj_step rate of the CMD roller model vs gymnasium's InvertedPendulum-v5 model.

Everything runs in this one process, one thread unless stated. Baseline: the MJCF that
gymnasium's ``InvertedPendulum-v5`` loads (``gymnasium/envs/mujoco/assets/inverted_pendulum.xml``),
stepped with bare ``mujoco.mj_step`` in the same Python loop as the CMD models.

Columns:
  us/step       wall time of one mj_step (median of ``--repeats`` timed blocks)
  ratio         InvertedPendulum us/step divided by this model's (target: 12 rollers >= 0.25);
                timed blocks are interleaved and the ratio is the median of per-round ratios
  sim s / wall s simulated seconds per wall second at the model's own timestep (one thread)
  batch         steps/s with ``mujoco.rollout`` over ``--batch`` independent copies on
                ``--threads`` threads (constant zero torques; the "damping" rolling-friction
                variant, since rollout cannot apply the per-step ground torque)

Usage: ``.venv/bin/python benchmarks/bench_mujoco.py [--steps 4000] [--threads 2]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mujoco  # noqa: E402


def _time_steps(model, data, n: int, repeats: int) -> float:
    for _ in range(50):
        mujoco.mj_step(model, data)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, data)
        times.append((time.perf_counter() - t0) / n)
    return float(np.median(times))


def _batched(model, batch: int, nstep: int, threads: int) -> float:
    from mujoco import rollout

    data0 = mujoco.MjData(model)
    mujoco.mj_forward(model, data0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data0, state, spec)
    init = np.tile(state, (batch, 1))
    ctrl = np.zeros((batch, nstep, model.nu))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    rollout.rollout(model, datas, init, ctrl[:, :10], nstep=10)  # warm up
    t0 = time.perf_counter()
    rollout.rollout(model, datas, init, ctrl, nstep=nstep)
    return batch * nstep / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--batch-steps", type=int, default=500)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rollers", type=int, nargs="+", default=[8, 12, 20])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--out", default=None, help="also write the table (markdown) here")
    args = ap.parse_args(argv)

    import gymnasium

    from cmd_env.model.params import CMDParams
    from cmd_env.mujoco.builder import MujocoOptions, build

    xml = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "inverted_pendulum.xml"
    ip = mujoco.MjModel.from_xml_path(str(xml))
    params = CMDParams.preset(args.preset)
    models = [("InvertedPendulum-v5 model (baseline)", ip, True)]
    for n in args.rollers:
        for rf in ("torque", "damping"):
            m = build(params, n, MujocoOptions(rolling_friction=rf)).model
            label = f"CMD {n} rollers ({'bare mj_step' if rf == 'torque' else 'rollout variant'})"
            models.append((label, m, rf == "damping"))
    datas = []
    for _, m, _ in models:
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        datas.append(d)
    # interleave the timed blocks (baseline, model, baseline, ...) so that load from other
    # processes hits all models alike; ratios are medians of per-round ratios
    per = [[] for _ in models]
    for _ in range(args.repeats):
        for k, (_, m, _) in enumerate(models):
            per[k].append(_time_steps(m, datas[k], args.steps, 1))
    per = np.array(per)
    ratios = np.median(per[0][None, :] / per, axis=1)
    rows = []
    for k, (label, m, batch) in enumerate(models):
        us = float(np.median(per[k]))
        b = _batched(m, args.batch, args.batch_steps, args.threads) if batch else float("nan")
        rows.append((label, m.nv, us, float(ratios[k]), m.opt.timestep / us, b))

    lines = [
        f"mj_step benchmark, preset={args.preset}, one thread unless noted; "
        f"MuJoCo {mujoco.__version__}, {os.cpu_count()} CPUs visible",
        "",
        f"| model | nv | us/step | ratio vs InvertedPendulum | sim s / wall s | "
        f"rollout steps/s ({args.batch} copies, {args.threads} threads) |",
        "|---|---|---|---|---|---|",
    ]
    for label, nv, us, ratio, rt, batch in rows:
        lines.append(f"| {label} | {nv} | {us * 1e6:.1f} | {ratio:.2f} | {rt:.0f} | "
                     f"{'-' if np.isnan(batch) else f'{batch:.0f}'} |")
    r12 = [r for r in rows if r[0].startswith("CMD 12 rollers (bare")]
    if r12:
        lines.append("")
        lines.append(f"target: 12-roller model >= 0.25x InvertedPendulum-v5 mj_step rate: "
                     f"{r12[0][3]:.2f}x -> {'MET' if r12[0][3] >= 0.25 else 'NOT MET'}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
