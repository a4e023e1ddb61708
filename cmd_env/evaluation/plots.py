"""Leaderboard figures (matplotlib, Agg canvas; no pyplot state, no display needed).

Per table (suite x task x backend): bars of the IQM and mean tracking score with their 95 % CIs,
and performance profiles (fraction of runs x scenarios with tracking score <= tau, with
bootstrap bands; rliable's ``plot_performance_profiles``). Per sweep variable of a table:
robustness curves (mean tracking score and falls vs the sweep value). Per run directory with a
``trajectories.npz``: example trajectories.

``trajectories.npz`` convention (written by whoever records trajectories; optional): arrays
keyed ``"<group>/<signal>"`` -- typically the group is a scenario id -- or plain ``"<signal>"``
(group ``""``). A group is plotted when it has a 1-D ``t`` [s]; every other array of the group
whose first dimension equals ``len(t)`` is one panel (2-D arrays: one line per column), at most
:data:`MAX_PANELS` panels and :data:`MAX_GROUPS` groups per file, taken in sorted order.

PNG bytes are not deterministic across matplotlib versions; the figures are regenerated, not
compared. Files are written atomically.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cmd_env.evaluation import aggregate

MAX_GROUPS = 3
MAX_PANELS = 6
_DPI = 110


def _figure(w: float, h: float, nrows: int = 1, ncols: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig, path: Path) -> Path:
    from cmd_env.provenance import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return write_atomic(path, buf.getvalue())


def _finite_or(x: float, fallback: float) -> float:
    return x if np.isfinite(x) else fallback


def bars(table, path: Path) -> Path:
    """Horizontal bars: IQM and mean tracking score per entry with 95 % CI whiskers."""
    rows = list(table.rows)
    fig, axes = _figure(7.0, 1.2 + 0.45 * len(rows) * 2)
    ax = axes[0, 0]
    y = np.arange(len(rows))
    finite = [v for r in rows for v in (r.iqm.high, r.mean.high) if np.isfinite(v)]
    cap = max(finite, default=1.0) * 1.05 or 1.0
    for off, name, color in ((-0.2, "iqm", "C0"), (0.2, "mean", "C1")):
        pts = np.array([_finite_or(getattr(r, name).point, cap) for r in rows])
        lo = np.array([_finite_or(getattr(r, name).low, cap) for r in rows])
        hi = np.array([_finite_or(getattr(r, name).high, cap) for r in rows])
        ax.barh(y + off, pts, height=0.38, color=color, alpha=0.8,
                label="IQM" if name == "iqm" else "mean")
        ax.errorbar(pts, y + off, xerr=np.vstack([pts - lo, hi - pts]), fmt="none",
                    ecolor="k", capsize=3, lw=1)
    ax.set_yticks(y, [r.entry for r in rows])
    ax.invert_yaxis()
    ax.set_xlabel("tracking score (lower is better), 95 % CI")
    ax.set_title(f"{table.task} · {table.backend} · suite {table.suite}")
    ax.legend(loc="lower right")
    return _save(fig, path)


def profile(table, path: Path, *, reps: int, seed: int) -> Path:
    """Performance profiles of the tracking score with bootstrap bands."""
    from rliable import plot_utils

    mats = {r.entry: r.metrics["tracking_score"] for r in table.results}
    taus = aggregate.profile_taus(list(mats.values()))
    prof, band = {}, {}
    for name, m in mats.items():
        p, lo, hi = aggregate.performance_profile(m, taus, reps=reps, seed=seed)
        prof[name], band[name] = p, (lo, hi)
    fig, axes = _figure(6.5, 4.0)
    ax = axes[0, 0]
    plot_utils.plot_performance_profiles(
        prof, taus, performance_profile_cis=band, ax=ax,
        xlabel=r"tracking score $\tau$",
        ylabel=r"fraction of runs x scenarios with score $\leq \tau$",
        labelsize="medium", ticklabelsize="small",
    )
    ax.legend(loc="lower right", fontsize="small")
    ax.set_title(f"{table.task} · {table.backend} · suite {table.suite}", fontsize="medium")
    return _save(fig, path)


def robustness(table, sweep: str, curves: dict, path: Path) -> Path:
    """Mean tracking score and fall fraction vs the sweep value, one line per entry."""
    fig, axes = _figure(6.5, 5.0, nrows=2)
    for entry in [r.entry for r in table.rows if r.entry in curves]:
        pts = curves[entry]
        v = np.array([p[0] for p in pts])
        axes[0, 0].plot(v, [p[1] for p in pts], marker="o", label=entry)
        axes[1, 0].plot(v, [p[2] / p[3] for p in pts], marker="o", label=entry)
    axes[0, 0].set_ylabel("mean tracking score")
    axes[1, 0].set_ylabel("fall fraction")
    axes[1, 0].set_ylim(-0.05, 1.05)
    axes[1, 0].set_xlabel(sweep)
    axes[0, 0].legend(fontsize="small")
    axes[0, 0].set_title(f"{table.task} · {table.backend} · suite {table.suite}: {sweep}")
    return _save(fig, path)


def trajectory_groups(npz_path) -> tuple[str, ...]:
    """The plottable groups of a ``trajectories.npz`` (see the module docstring), sorted, at
    most :data:`MAX_GROUPS`."""
    with np.load(npz_path, allow_pickle=False) as z:
        keys = list(z.files)
        groups = sorted({k.rsplit("/", 1)[0] if "/" in k else "" for k in keys})
        ok = [g for g in groups if (f"{g}/t" if g else "t") in keys
              and z[f"{g}/t" if g else "t"].ndim == 1]
    return tuple(ok[:MAX_GROUPS])


def trajectory(npz_path, group: str, path: Path, title: str) -> Path:
    """Panels of one trajectory group against its time axis."""
    prefix = f"{group}/" if group else ""
    with np.load(npz_path, allow_pickle=False) as z:
        t = np.asarray(z[prefix + "t"], dtype=float)
        names = sorted(k[len(prefix):] for k in z.files
                       if k.startswith(prefix) and "/" not in k[len(prefix):]
                       and k != prefix + "t")
        series = [(n, np.asarray(z[prefix + n], dtype=float)) for n in names]
    series = [(n, a) for n, a in series if a.ndim in (1, 2) and a.shape[0] == t.size]
    series = series[:MAX_PANELS] or [("(no signals)", np.full(t.size, np.nan))]
    fig, axes = _figure(7.0, 1.0 + 1.5 * len(series), nrows=len(series))
    for ax, (name, a) in zip(axes[:, 0], series, strict=True):
        ax.plot(t, a if a.ndim == 2 else a[:, None], lw=1)
        ax.set_ylabel(name)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(title)
    return _save(fig, path)


def write_figures(tables: Sequence, figures, *, reps: int, seed: int, progress=None) -> list[Path]:
    """Every figure of every table (see :class:`cmd_env.evaluation.leaderboard.Figures`);
    ``progress(done, total, label)`` once per table."""
    from cmd_env.evaluation.leaderboard import TRAJECTORY_FILE, robustness_curves

    d = Path(figures.directory)
    out: list[Path] = []
    for i, t in enumerate(tables):
        if progress is not None:
            progress(i + 1, len(tables), f"figures {t.key}")
        out.append(bars(t, d / figures.bars(t)))
        out.append(profile(t, d / figures.profile(t), reps=reps, seed=seed))
        if t.has_sweeps:
            for sweep, curves in robustness_curves(t).items():
                out.append(robustness(t, sweep, curves, d / figures.robustness(t, sweep)))
        for r in t.results:
            for g in r.trajectory_groups:
                title = f"{r.entry} · {t.task} · {t.backend}" + (f" · {g}" if g else "")
                out.append(trajectory(r.run_dir / TRAJECTORY_FILE, g,
                                      d / figures.trajectory(r, g), title))
    return out
