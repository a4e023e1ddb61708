"""``cmd-bench demo``: the benchmark in two minutes -- the paper's backstepping controllers and the
LQR scored by the evaluation harness on the small ``smoke`` suite, and their leaderboard.

Both baselines run through the harness exactly as any entry would (env observation in, env
action out, at their own 1 ms period, scored on the suite's 10 ms grid against the env's
constraint spec); the result files and the leaderboard go to ``results/demo/`` (git-ignored:
they record the commit that produced them), and the tables are printed.

    cmd-bench demo                                   # analytic backend, every smoke task
    cmd-bench demo --backend both --tasks BodyVelocity
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from cmd_env.cli import ArgumentParser


def main(argv=None) -> int:
    ap = ArgumentParser(prog="cmd-bench demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", default="smoke", help="suite name or path (default smoke)")
    ap.add_argument("--tasks", nargs="+", default=None, help="tasks (default: every task of the suite)")
    ap.add_argument("--backend", default="analytic", choices=["analytic", "mujoco", "both"])
    ap.add_argument("--out", default=None, help="output directory (default results/demo)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--plots", action="store_true",
                    help="also draw the leaderboard figures (PNG, matplotlib) under OUT/figures/")
    a = ap.parse_args(argv)
    from cmd_env import results_dir
    from cmd_env.evaluation import baseline, evaluate, leaderboard, load_suite
    from cmd_env.evaluation.entries import SUPPORTED

    t0 = time.perf_counter()
    suite = load_suite(a.suite)
    tasks = a.tasks or sorted(suite.tasks)
    for t in tasks:
        suite.task(t)
    out = Path(a.out) if a.out else results_dir() / "demo"
    runs = out / "runs"
    backends = ["analytic", "mujoco"] if a.backend == "both" else [a.backend]
    print(f"cmd-bench demo: backstepping and LQR on suite {suite.name!r} ({', '.join(tasks)}; {', '.join(backends)})",
          file=sys.stderr)
    print("  (the first run compiles the env kernels: up to a minute on a fresh install)", file=sys.stderr)
    for kind in ("backstepping", "lqr"):
        for task in tasks:
            if task not in SUPPORTED[kind]:
                continue
            for be in backends:
                t1 = time.perf_counter()
                r = evaluate(baseline(kind), suite, task, be, out_dir=runs, workers=a.workers, progress=True)
                print(f"  {kind:<13} {task:<17} {be:<8} {len(r['scenarios'])} scenario(s) "
                      f"{time.perf_counter() - t1:5.1f} s", file=sys.stderr)
    md = out / "leaderboard.md"
    argv = ["--results", str(runs), "--out", str(md), "--figures", str(out / "figures"), "--quiet"]
    rc = leaderboard.main(argv + ([] if a.plots else ["--no-plots"]))
    if rc:
        return rc
    text = md.read_text()
    if not a.plots:  # the markdown links the figures either way; none were drawn: don't print dead links
        text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("Figures: ")) + "\n"
        print("(figures not drawn: add --plots)", file=sys.stderr)
    print(text)
    print(f"demo finished in {time.perf_counter() - t0:.1f} s; result files under {runs}", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
