"""Reproductions of the paper's controller figures (Figs 5-8, 11, 12) on the analytic model.

Called by ``cmd-bench figures`` (:func:`make_figures`) and ``cmd-bench check-paper``
(:func:`paper_check_rows`). Scenarios and metrics: :mod:`baselines.scenarios` (defined in
``configs/baselines/figures.yaml``). Figs 6, 8 and 12 are the paper's *experiments*; here they
are simulated with the same references and constraints, for later comparison.
"""

from __future__ import annotations

import math
from pathlib import Path

from cmd_env.reports.formatting import sig

FIGS = ("fig5", "fig6", "fig7", "fig8", "fig11", "fig12")
TITLES = {
    "fig5": "Fig 5 (simulation): body velocity, ref (1, 1, 4)",
    "fig6": "Fig 6 (experiment, simulated here): body velocity, ref (1, 0, 2)",
    "fig7": "Fig 7 (simulation): inertial velocity, ref (1, 1, 6)",
    "fig8": "Fig 8 (experiment, simulated here): inertial velocity, ref (0, 1, 3)",
    "fig11": "Fig 11 (simulation): position, ref (2, 2, 2 pi)",
    "fig12": "Fig 12 (experiment, simulated here): position, ref (2, 2, 2 pi)",
}


def _plot(name, out_dir: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from baselines.scenarios import build, run_scenario
    from baselines.simulate import inertial_velocities

    r, m, s = run_scenario(name)
    c, _ = build(name)
    t, p, v = r["t"], r["p"], r["v"]
    tc = t[:-1]
    ref = s["reference"]
    kind = s["controller"]
    fig, ax = plt.subplots(2, 3, figsize=(14, 7), constrained_layout=True)
    ax = ax.ravel()
    if kind == "body_velocity":
        g = c.gains
        for k, (lab, col) in enumerate((("v_x", "C0"), ("v_y", "C1"), ("phi_dot", "C2"))):
            ax[0].plot(t, v[:, k], col, label=lab)
            ax[0].axhline(ref[k], color=col, ls=":", lw=0.8)
        ax[0].set_ylabel("body velocities [m/s, rad/s]")
        w1lab, w1, w1bar = "w_1", r["w1"], g.w_bar_1
    else:
        g = c.gains if kind == "inertial_velocity" else c.inner.gains
        xd, yd = inertial_velocities(p, v)
        ax[0].plot(t, xd, "C0", label="x_dot")
        ax[0].plot(t, yd, "C1", label="y_dot")
        ax[0].plot(t, v[:, 2], "C2", label="phi_dot")
        if kind == "inertial_velocity":
            for k, col in enumerate(("C0", "C1", "C2")):
                ax[0].axhline(ref[k], color=col, ls=":", lw=0.8)
        else:
            ax[0].plot(tc, r["x_dot_r"], "C0:", lw=0.8, label="x_dot_r")
            ax[0].plot(tc, r["y_dot_r"], "C1:", lw=0.8, label="y_dot_r")
            ax[0].plot(tc, r["phi_dot_r"], "C2:", lw=0.8, label="phi_dot_r")
        ax[0].set_ylabel("inertial velocities [m/s, rad/s]")
        w1lab, w1, w1bar = "w_1 - phi_dot v_y", r["q"], g.v_bar_xf
    ax[0].legend(fontsize=8)
    ax[1].plot(t, p[:, 3], label="theta_p")
    ax[1].plot(tc, r["theta_pr"], "--", label="theta_pr")
    ax[1].plot(tc, r["theta_star"], ":", label="f^-1_vy,ss")
    for sg in (-1, 1):
        ax[1].axhline(sg * g.theta_bar_p, color="k", lw=0.6)
    ax[1].set_ylabel("lean [rad]")
    ax[1].legend(fontsize=8)
    ax[2].plot(tc, p[:-1, 3] - r["theta_pr"])
    ax[2].set_ylabel("theta_p - theta_pr [rad]")
    ax[3].plot(tc, w1, label=w1lab)
    ax[3].plot(tc, r["w2"], label="w_2")
    for sg in (-1, 1):
        ax[3].axhline(sg * w1bar, color="C0", lw=0.6, ls="--")
        ax[3].axhline(sg * g.w_bar_2, color="C1", lw=0.6, ls="--")
    ax[3].set_ylabel("outer-loop inputs [m/s^2, rad/s^2]")
    ax[3].legend(fontsize=8)
    ax[4].plot(tc, r["tau"])
    ax[4].set_ylabel("wheel torques [N m]")
    if kind == "position":
        ax[5].plot(t, p[:, 0], label="x")
        ax[5].plot(t, p[:, 1], label="y")
        ax[5].plot(t, p[:, 2], label="phi")
        for k, col in enumerate(("C0", "C1", "C2")):
            ax[5].axhline(ref[k], color=col, ls=":", lw=0.8)
        ax[5].set_ylabel("pose [m, rad]")
        ax[5].legend(fontsize=8)
    else:
        ax[5].plot(p[:, 0], p[:, 1])
        ax[5].set_aspect("equal", adjustable="datalim")
        ax[5].set_xlabel("x [m]")
        ax[5].set_ylabel("y [m]")
    for a in ax[:5]:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    fig.suptitle(TITLES[name] + " -- analytic model, paper preset")
    path = Path(out_dir) / f"{name}_{kind}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def make_figures(out_dir, only=None, progress=None) -> dict[str, str]:
    """Write one PNG per scenario (those in ``only``, default all) into ``out_dir``; returns
    ``{name: path}``. ``progress(name)`` is called before each figure."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name in FIGS:
        if only and name not in only:
            continue
        if progress is not None:
            progress(name)
        paths[name] = _plot(name, out_dir)
    return paths


def _f(x, nd=3):
    if isinstance(x, float) and math.isinf(x):
        return "never"
    if isinstance(x, float):
        return sig(x, nd)  # round-off of an exact zero prints as 0 (deterministic report)
    return f"{x:.{nd}g}"


def paper_check_rows(progress=None) -> list[tuple[str, str, str]]:
    """``(quantity, ours, paper)`` rows for results/paper_checks.md; ``progress(name)`` is
    called before each scenario is simulated (``run_scenario`` caches them)."""
    from baselines.scenarios import run_scenario

    if progress is not None:
        for name in FIGS:
            progress(name)
            run_scenario(name)
    rows = []
    _, m, _ = run_scenario("fig5")
    rows += [
        ("Fig 5 settling time (|error| <= 0.02 max(|ref|, 1)) v_x / v_y / phi_dot [s]",
         f"{_f(m['t_s(v_x)'])} / {_f(m['t_s(v_y)'])} / {_f(m['t_s(phi_dot)'])}", "asymptotic convergence"),
        ("Fig 5 final theta_p - f^-1_vy,ss(0) [rad]", _f(m["final theta_p - theta_ss"]),
         "theta_p -> theta_p,ss"),
        ("Fig 5 theta_p,ss for (1, 1, 4) [rad]", _f(m["theta_ss"], 4), "not printed"),
        ("Fig 5 max |theta_pr|/0.6, |w_1|/2, |w_2|/4",
         f"{_f(m['max |theta_pr|/theta_bar'])}, {_f(m['max |w1|/w_bar_1'])}, {_f(m['max |w2|/w_bar_2'])}",
         "all < 1 (constraints held)"),
        ("Fig 5 max |theta_p - theta_pr| [rad]", _f(m["max |theta_p - theta_pr|"]), "small"),
    ]
    _, m, s = run_scenario("fig7")
    a, b = m["rms window"]
    rows += [
        # the paper does not define the normalisation of its 4.1 %: both readings are reported
        (f"Fig 7 RMS inertial velocity error, t in [{a:g}, {b:g}] s [%]; headline: "
         "sqrt(mean(e_x^2 + e_y^2)) / |(x_dot_r, y_dot_r)| (= sqrt 2 m/s)",
         _f(m["rms velocity error %"]), "4.1 (normalisation not stated)"),
        (f"Fig 7 RMS inertial velocity error, t in [{a:g}, {b:g}] s [%]; alternative: "
         "sqrt(mean(e_x^2 + e_y^2)) / per-axis reference (1 m/s)",
         _f(m["rms velocity error % (per-axis ref)"]), "4.1 (normalisation not stated)"),
        ("Fig 7 RMS x_dot / y_dot error (per axis) [%]: of |v_r|; of the per-axis reference (1 m/s)",
         f"{_f(m['rms x_dot error %'])} / {_f(m['rms y_dot error %'])}; "
         f"{_f(m['rms x_dot error % (per-axis ref)'])} / {_f(m['rms y_dot error % (per-axis ref)'])}", "-"),
        ("Fig 7 max |theta_pr|/0.4, |w_1 - phi_dot v_y|/2, |w_2|/4",
         f"{_f(m['max |theta_pr|/theta_bar'])}, {_f(m['max |w1 - phidot vy|/v_bar_xf'])}, {_f(m['max |w2|/w_bar_2'])}",
         "all < 1"),
        ("Fig 7 phi_dot at t_end / settling time [rad/s, s]", f"{_f(m['final phi_dot'], 4)} / {_f(m['t_s(phi_dot)'])}", "-"),
    ]
    _, m, _ = run_scenario("fig8")
    rows += [
        ("Fig 8 (experiment; simulated) RMS x_dot / y_dot error [%]",
         f"{_f(m['rms x_dot error %'])} / {_f(m['rms y_dot error %'])}",
         "4.2 / 7.1 (caption), 10.8 / 7.8 (text); experiment"),
    ]
    _, m, _ = run_scenario("fig11")
    rows += [
        ("Fig 11 time to position error < 2 cm [s]", _f(m["t(position error < 2 cm)"]), "-"),
        ("Fig 11 overshoot x / y [m], phi [rad]",
         f"{_f(m['overshoot x [m]'])} / {_f(m['overshoot y [m]'])}, {_f(m['overshoot phi [rad]'])}",
         "minimal overshoot"),
        ("Fig 11 max |(x_dot_r, y_dot_r)|/v_bar, max speed [m/s]",
         f"{_f(m['max |(x_dot_r, y_dot_r)|/v_bar'])}, {_f(m['max speed [m/s]'])}", "< 1 (v_bar = 1)"),
        ("Fig 11 max |theta_pr|/0.6, |w_1 - phi_dot v_y|/3, |w_2|/15",
         f"{_f(m['max |theta_pr|/theta_bar'])}, {_f(m['max |w1 - phidot vy|/v_bar_xf'])}, {_f(m['max |w2|/w_bar_2'])}",
         "all < 1"),
    ]
    proj = sum(run_scenario(n)[1]["diagnostics"]["barrier_projections"] for n in FIGS)
    sat = sum(run_scenario(n)[1]["diagnostics"]["theta_star_saturated"] for n in FIGS)
    rows.append(("Figs 5-12 barrier projections / saturated f^-1 steps", f"{proj} / {sat}", "0 / 0 (constraints held)"))
    return rows


__all__ = ["FIGS", "make_figures", "paper_check_rows"]
