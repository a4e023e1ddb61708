"""``cmd-bench figures``: regenerate the paper-figure reproductions under ``results/figures/``.

* ``fig3`` -- the PFL closed loop (eqs 51-72) under a 0.25 Hz unit square wave on each of
  ``w = (v_x_dot, phi_ddot, theta_p_ddot)``: triangular ``v_x``, ``phi_dot``, ``theta_p_dot``,
  ``v_y`` unbounded. The square wave is ``sign(cos(2 pi 0.25 t))`` (first half-pulse 1 s), so
  the triangles are zero-mean and ``theta_p`` stays in [0, 1] rad; with ``sign(sin(.))``
  ``theta_p`` would ramp by 4 rad per period into the singularity of P(x) at 2.15 rad.
* ``fig4`` -- the cross-section of A_ss through (v_x, phi_dot) at ``v_y_dot,ss = 0``,
  ``v_y = 0``, colour = ``theta_p,ss``.
* ``fig5``, ``fig7``, ``fig11`` (and the experiments' references ``fig6``, ``fig8``, ``fig12``)
  -- the backstepping controllers, from ``cmd_env.reports.baseline_figures``.

Progress: one line per figure on stderr (all figures take ~1-2 min). The numbers of Figs 3-4 go
to ``results/figures/figure_numbers.md`` (read by ``cmd-bench check-paper``), deterministic (no
commit, no timing; round-off level errors print as ``< 1e-12``), and only when both Fig 3 and
Fig 4 were made: ``--only`` with a subset leaves the checked-in file alone. The commit and the
wall times go to the untracked ``results/timings/figures.txt``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from cmd_env.model import CMDParams, rk4_integrate
from cmd_env.cli import ArgumentParser
from cmd_env.reports.formatting import small

FIG3_FREQ = 0.25
NUMBERS_FILE = "figure_numbers.md"  # read by ``cmd-bench check-paper``


def square_wave(t, freq=FIG3_FREQ):
    """Unit square wave ``sign(cos(2 pi f t))`` with the value at a switching instant taken
    from the half-period that starts there (right-continuous)."""
    phase = (np.asarray(t) * freq + 0.25) % 1.0
    return np.where(phase < 0.5, 1.0, -1.0)


def fig3_data(params: CMDParams, t_end: float = 8.0, dt: float = 1e-3, progress: bool = False):
    """Simulate the PFL closed loop; returns dict of arrays (t, x (n, 8), w (n, 3), tau).

    ``progress``: periodic lines on stderr (``cmd-bench figures``)."""
    from cmd_env.pfl.core import closed_loop_rhs, w_to_tau

    n = int(round(t_end / dt))
    x = np.zeros(8)
    X = [x]
    bar = None
    if progress:
        from cmd_env.cli import Progress

        bar = Progress("figures: fig3 PFL closed loop", t_end, unit="s simulated", every=5.0)
    for k in range(n):
        if bar is not None and k % 100 == 0:
            bar.update(k * dt)
        # w is constant over each step (dt divides the half period) and switches exactly
        w = np.full(3, float(square_wave(k * dt)))
        _, xs = rk4_integrate(lambda _t, y: closed_loop_rhs(y, w, params), x, dt, 1, t0=k * dt)
        x = xs[-1]
        X.append(x)
    if bar is not None:
        bar.close()
    t = dt * np.arange(n + 1)
    X = np.array(X)
    W = np.repeat(square_wave(t)[:, None], 3, axis=1)
    tau = w_to_tau(X[:, :4], X[:, 4:], W, params)
    return dict(t=t, x=X, w=W, tau=tau)


def fig3(out_dir: Path, params: CMDParams) -> tuple[str, list[tuple[str, str, str]]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = fig3_data(params, progress=True)
    t, X, W, tau = d["t"], d["x"], d["w"], d["tau"]
    # the linear subsystems must follow the integrals of w exactly
    integ = np.concatenate([[0.0], np.cumsum(W[:-1, 0]) * (t[1] - t[0])])
    err = float(np.max(np.abs(X[:, [4, 6, 7]] - integ[:, None])))
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for lab, idx, ls in [("v_x [m/s]", 4, "-"), ("phi_dot [rad/s]", 6, "--"), ("theta_p_dot [rad/s]", 7, ":")]:
        ax[0].plot(t, X[:, idx], ls, label=lab)
    ax[0].plot(t, W[:, 0], "k", lw=0.6, label="w_j (each)")
    ax[0].legend(fontsize=8)
    ax[0].set_title("Fig 3: PFL closed loop, 0.25 Hz unit square wave on each w (paper preset)")
    ax[1].plot(t, X[:, 5], label="v_y [m/s] (unbounded)")
    ax[1].plot(t, X[:, 3], label="theta_p [rad]")
    ax[1].legend(fontsize=8)
    for i in range(tau.shape[1]):
        ax[2].plot(t, tau[:, i], label=f"tau_{i + 1}")
    ax[2].set_ylabel("wheel torque [N m]")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / "fig3_pfl_square_wave.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    rows = [
        ("Fig 3: max abs((v_x, phi_dot, theta_p_dot) - integral of w) over 8 s", small(err), "0 (linear)"),
        ("Fig 3: v_y at t = 8 s (grows without bound)", f"{X[-1, 5]:.3f} m/s", "unbounded"),
        ("Fig 3: max abs(tau) (well defined, singularity avoided)", f"{np.max(np.abs(tau)):.3f} N m", "finite"),
    ]
    return str(path), rows


def fig4(out_dir: Path, params: CMDParams) -> tuple[str, list[tuple[str, str, str]]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cmd_env.analysis.steady_state import A_ss_section

    vx = np.linspace(-3.0, 3.0, 121)
    dphi = np.linspace(-12.0, 12.0, 121)
    th = A_ss_section(vx, dphi, params)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    im = ax.pcolormesh(vx, dphi, th, shading="auto", cmap="coolwarm")  # th: (phi_dot, v_x)
    fig.colorbar(im, ax=ax, label="theta_p,ss [rad]")
    ax.set_xlabel("v_x [m/s]")
    ax.set_ylabel("phi_dot [rad/s]")
    ax.set_title("Fig 4: A_ss at v_y_dot,ss = 0, v_y = 0 (|theta_p| <= pi/2; blank: none)", fontsize=10)
    fig.tight_layout()
    path = out_dir / "fig4_A_ss_section.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    feasible = float(np.mean(np.isfinite(th)))
    rows = [("Fig 4: feasible fraction of the (v_x, phi_dot) grid [-3,3] x [-12,12]", f"{feasible:.2f}", "large set about the origin")]
    return str(path), rows


OWN = {"fig3": fig3, "fig4": fig4}
BASELINE_FIGS = ("fig5", "fig6", "fig7", "fig8", "fig11", "fig12")


def make_all(out_dir: Path, only=None, params: CMDParams | None = None, progress=None):
    """Write the figures; returns ``(paths, rows)`` with the numbers for paper_checks.

    ``progress(name)`` is called before each figure is made."""
    params = params or CMDParams.paper()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths, rows = {}, []
    for name, fn in OWN.items():
        if only and name not in only:
            continue
        if progress is not None:
            progress(name)
        p, r = fn(out_dir, params)
        paths[name] = p
        rows += r
    if not only or any(n in BASELINE_FIGS for n in only):
        from cmd_env.reports.baseline_figures import make_figures

        paths.update(make_figures(out_dir, only=only, progress=progress))
    return paths, rows


def numbers_text(rows) -> str:
    """The deterministic ``figure_numbers.md`` (no commit, no timing)."""
    cell = lambda c: str(c).replace("|", "\\|")  # noqa: E731
    lines = ["Numbers from `cmd-bench figures` (Figs 3 and 4; regenerate, do not edit):", "",
             "| quantity | ours | paper |", "|---|---|---|"]
    lines += [f"| {cell(q)} | {cell(o)} | {cell(p)} |" for q, o, p in rows]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = ArgumentParser(prog="cmd-bench figures", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=list(OWN) + list(BASELINE_FIGS),
                    help="subset of figures (default all)")
    ap.add_argument("--out", default=None, help="output directory (default results/figures)")
    args = ap.parse_args(argv)
    from cmd_env import results_dir
    from cmd_env.provenance import write_atomic
    from cmd_env.reports.formatting import write_side_file

    out = Path(args.out) if args.out else results_dir() / "figures"
    wanted = [n for n in list(OWN) + list(BASELINE_FIGS) if not args.only or n in args.only]
    t0 = time.perf_counter()
    walls: list[str] = []
    state = {"name": None, "t": t0}

    def progress(name):
        now = time.perf_counter()
        if state["name"] is not None:
            walls.append(f"{state['name']}: {now - state['t']:.1f} s")
        state["name"], state["t"] = name, now
        i = wanted.index(name) + 1
        print(f"figures: [{i}/{len(wanted)}] {name} ({now - t0:.0f} s elapsed)",
              file=sys.stderr, flush=True)

    paths, rows = make_all(out, args.only, progress=progress)
    now = time.perf_counter()
    if state["name"] is not None:
        walls.append(f"{state['name']}: {now - state['t']:.1f} s")
    print(f"figures: done in {now - t0:.1f} s", file=sys.stderr, flush=True)
    for name, p in paths.items():
        print(f"{name}: {p}")
    for q, ours, paper in rows:
        print(f"  {q}: {ours} (paper: {paper})")
    if all(n in paths for n in OWN):
        write_atomic(out / NUMBERS_FILE, numbers_text(rows))
        print(f"wrote {out / NUMBERS_FILE}")
    elif rows:
        print(f"{out / NUMBERS_FILE} not updated: it needs both {' and '.join(OWN)} "
              "(run without --only)")
    if args.out is None:
        side = write_side_file("figures", walls + [f"wall time: {now - t0:.1f} s",
                                                   f"figures: {' '.join(paths)}"])
        print(f"wrote {side} (timings; untracked)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
