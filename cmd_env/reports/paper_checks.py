"""``cmd-bench check-paper``: the model against the paper's printed numbers, both presets.

Prints and writes ``results/paper_checks.md``: eq (78) coefficients next to the paper's (read
off the model numerically, and from our closed-form derivation, with an explanation for each
that differs), the linearisation (eq 32) and what it adds to the paper's sparsity pattern,
controllability and accessibility (Theorems 1-2, eqs 45-50), the singular pitch of P(x)
(eq 51), the zero-dynamics constants (eq 75), the friction figures against the author's
trajectories, and -- when the baselines are installed -- the controller reproductions.

The complete report (both presets, with the controller reproductions) goes to the checked-in
``results/paper_checks.md``; a partial selection (``--preset paper``, ``--no-baselines``) goes to
the untracked ``results/paper_checks-<selection>.md`` unless ``--out`` says otherwise, so a
partial run never overwrites the checked-in report. The report is deterministic (fixed
significant digits, round-off of exact zeros printed as 0, see
:mod:`cmd_env.reports.formatting`); the Newton timing, the commit and the wall time go to the
untracked ``results/timings/paper_checks.txt``. Progress (one line per section) goes to stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from cmd_env.model import CMDParams, friction_matrix, linearize
from cmd_env.cli import ArgumentParser
from cmd_env.reports.formatting import clean, complex_sig, small

ALL_PRESETS = ("paper", "prototype")

PAPER_EQ78 = dict(a=0.03, b=0.072, c=0.20, d=0.13, e=0.0091, f=0.030, g=9.8, h=0.038, i=0.54)
REQUIRED_EQ78 = ("a", "c", "d", "f", "g", "h", "i")  # the 7 % acceptance set


def eq78_closed_forms(params: CMDParams) -> dict:
    """Our hand derivation of the eq (78) coefficients (symmetric wheel layouts).

    From eliminating ``u_2`` between the v_y and theta_p rows of eq (28) under the PFL:
    ``i = (r_w (m_p + n m_w) + n I_wx / r_w) / (m_p h)``, ``a = f = r_w``,
    ``c = (I_px + m_p h^2) / (m_p h) - r_w i``, ``d = n k_rw / (r_w m_p h)`` (the wheel--body
    friction k_vw cancels between the rows), ``g`` = gravity, ``h = n I_wx / (r_w m_p h)``,
    ``b = h_cm + (I_py - I_pz) / (m_p h)`` and ``e = b i - r_w``.
    """
    P = params
    n, mph = P.n_w, P.m_p * P.h
    i = (P.r_w * (P.m_p + n * P.m_w) + n * P.I_wx / P.r_w) / mph
    b = P.h + (P.I_p[1] - P.I_p[2]) / mph
    return dict(
        a=P.r_w,
        b=b,
        c=(P.I_p[0] + P.m_p * P.h**2) / mph - P.r_w * i,
        d=n * P.k_rw / (P.r_w * mph),
        e=b * i - P.r_w,
        f=P.r_w,
        g=P.g,
        h=n * P.I_wx / (P.r_w * mph),
        i=i,
    )


EQ78_NOTES = {
    "b": "b = h + (I_py - I_pz)/(m_p h). The paper's 0.072 equals h_cm: its value drops the "
    "tilt-dependent yaw inertia term (I_py - I_pz) sin(th) cos(th) phi_dot^2 of the pendulum "
    "(equivalently I_py = I_pz). With I_py = I_pz our formula gives b = 0.072 exactly.",
    "e": "e = b i - r_w follows from b; with the paper's b = 0.072 it gives 0.0092 (paper 0.0091).",
    "h": "h = n I_wx / (r_w m_p h): 0.0359 with Table I (paper 0.038, 5.5 % off; within 7 %).",
    "d": "d = n k_rw / (r_w m_p h) (k_vw cancels); roller friction does not enter d.",
}


def _fmt(x, nd=4):
    if isinstance(x, (float, np.floating)):
        x = clean(x)
        if x == 0:
            return "0"
        if abs(x) >= 1e4 or abs(x) < 1e-3:
            return f"{x:.3e}"
        return f"{x:.{nd}g}"
    return str(x)


def _table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_fmt(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return out


def eq78_section(params: CMDParams) -> tuple[list[str], dict]:
    from cmd_env.analysis.steady_state import eq78_coefficients

    num = eq78_coefficients(params)
    cf = eq78_closed_forms(params)
    rows, status = [], {}
    for k in "abcdefghi":
        paper = PAPER_EQ78[k]
        err = (num[k] - paper) / paper
        ok = abs(err) <= 0.07
        status[k] = ok
        note = "" if ok else EQ78_NOTES.get(k, "")
        rows.append((k, num[k], cf[k], paper, f"{100 * err:+.1f} %", "yes" if ok else "no", note))
    lines = _table(
        ["coef", "model (numerical)", "closed form", "paper", "diff", "within 7 %", "explanation"],
        rows,
    )
    lines.append("")
    lines.append(
        f"The coefficient of the bare `v_x phi_dot` term (1 in eq 78) from the model: "
        f"{num['k_vxphi']:.6f}."
    )
    return lines, status


def linearisation_section(params: CMDParams) -> list[str]:
    from cmd_env.analysis.controllability import controllability_report

    r = controllability_report(params)
    A, B = r["A"], r["B"]
    names_x = ["x", "y", "phi", "theta_p", "v_x", "v_y", "phi_dot", "theta_p_dot"]
    names_u = ["u_1", "u_2", "u_3"]
    # eq (32)'s pattern over columns (theta_p, v_x, v_y, phi_dot, theta_p_dot) and B
    paper_A = {(4, 4), (5, 3), (5, 5), (5, 7), (6, 6), (7, 3), (7, 5), (7, 7)}
    paper_B = {(4, 0), (5, 1), (6, 2), (7, 1)}
    extra = []
    for i in range(4, 8):
        for j in range(8):
            if abs(A[i, j]) > 1e-12 and (i, j) not in paper_A:
                extra.append(f"A[{names_x[i]}_dot, {names_x[j]}] = {A[i, j]:.4g}")
        for j in range(3):
            if abs(B[i, j]) > 1e-12 and (i, j) not in paper_B:
                extra.append(f"B[{names_x[i]}_dot, {names_u[j]}] = {B[i, j]:.4g}")
    def _sorted(ev):  # clean first, so round-off cannot change the order
        return sorted((complex(clean(e.real), clean(e.imag, 1e-9)) for e in ev),
                      key=lambda z: (z.real, z.imag))

    eig = _sorted(r["eigenvalues_upright"])
    eig_d = _sorted(r["eigenvalues_hanging"])
    lines = ["Lower half of A (rows v_x_dot, v_y_dot, phi_ddot, theta_p_ddot; columns x..theta_p_dot):", ""]
    lines += _table(["row"] + names_x, [[names_x[i] + "_dot"] + list(A[i]) for i in range(4, 8)])
    lines += ["", "Lower half of B (input u):", ""]
    lines += _table(["row"] + names_u, [[names_x[i] + "_dot"] + list(B[i]) for i in range(4, 8)])
    lines += [
        "",
        "Eigenvalues upright: " + ", ".join(complex_sig(e) for e in eig),
        "",
        "Eigenvalues hanging (theta_p = pi): " + ", ".join(complex_sig(e) for e in eig_d),
        "",
        "Entries beyond eq (32)'s pattern (the coupling that sum(l_i cot(alpha_i)) = "
        f"{float(np.sum(params.l_arr / np.tan(params.alpha_arr))):.4g} creates through the "
        "wheel inertia and friction): " + ("; ".join(extra) if extra else "none"),
        "",
        f"Kalman rank (torque inputs): **{r['kalman_rank']}** of 8 (PBH: "
        f"{r['pbh_uncontrollable_modes']} uncontrollable modes). Omni-wheel / TWIP variant "
        f"(alpha = pi/2): rank **{r['kalman_rank_omniwheel']}** (paper: 8 and 6).",
    ]
    return lines


def accessibility_section(params: CMDParams) -> list[str]:
    from cmd_env.analysis.accessibility import (
        distribution_dimensions,
        linearisation_indices,
        sample_states,
    )

    lines = []
    cases = [("model", params), ("frictionless, h = 0", params.frictionless().replace(h=0.0, h_zero_ok=True))]
    for label, P in cases:
        d = distribution_dimensions(P, sample_states(10, seed=0))
        dims = ", ".join(f"{k}: {sorted(set(v[0].tolist()))}" for k, v in d.items())
        lines.append(f"- {label}, 10 random states (|theta_p| <= 1.2): {dims}; smallest kept "
                     f"singular value of Delta_3 {d['Delta_3'][1]:.2e} (rank tol 1e-8)")
        if label == "model":
            idx = linearisation_indices({k: int(v[0][0]) for k, v in d.items()})
            lines.append(
                f"- r = {idx['r']}, k* = {idx['k_star']}, n_lambda = {idx['n_lambda']} "
                "(paper: (3, 3, 0), (2, 2, 2, 0), 6)"
            )
    return lines


def pfl_section(params: CMDParams) -> list[str]:
    from cmd_env.pfl.core import f_vy, singular_pitch

    cf = eq78_closed_forms(params)
    th_s = singular_pitch(params)
    lines = [
        f"- P(x) (eq 51) is singular at |theta_p| = **{th_s:.4f} rad** (numerical root of det P); "
        f"arccos(-i) = {math.acos(-cf['i']):.4f} rad with i = {cf['i']:.4f}. The paper's "
        "'~2.4 rad' is not consistent with its own i = 0.54 (arccos(-0.54) = 2.141 rad): P is "
        "singular exactly where the v_y and theta_p rows stop being independent, "
        "M_24 = r_w M_22, i.e. cos(theta_p) + i = 0 -- the pole of eq (78). 2.4 rad would need "
        f"i = {-math.cos(2.4):.3f}.",
    ]
    # zero dynamics (75): w = 0, z5 = z7 = z8 = 0, frictionless
    P0 = params.frictionless()
    n = P0.n_w
    num_c = P0.g * P0.h * P0.m_p * P0.r_w
    den0 = n * P0.I_wx + (P0.m_p + n * P0.m_w) * P0.r_w**2
    den1 = P0.h * P0.m_p * P0.r_w
    th = np.linspace(-1.2, 1.2, 9)
    p = np.zeros((th.size, 4))
    p[:, 3] = th
    v = np.zeros((th.size, 4))
    v[:, 1] = 0.3
    model = f_vy(p, v, np.zeros(3), P0)
    formula = -num_c * np.sin(th) / (den0 + den1 * np.cos(th))
    err = float(np.max(np.abs(model - formula)))
    lines.append(
        f"- Zero dynamics (75), frictionless: z6_dot = -{num_c:.5g} sin(z4) / ({den0:.5g} + "
        f"{den1:.5g} cos(z4)); max |model - (75)| over |z4| <= 1.2: {small(err)} "
        "(non-minimum phase: no equilibrium for z4 != 0)."
    )
    return lines


def friction_section() -> list[str]:
    import pathlib

    from cmd_env import repo_root
    from cmd_env.analysis.calibration import calibrate_k_vr

    P = CMDParams.prototype()
    rows = []
    for fr in ("rayleigh", "eq23", "author"):
        rows.append((fr, -friction_matrix(P.replace(friction=fr))[0, 0]))
    lines = _table(["friction model (prototype)", "v_x viscous damping -F[0,0] [N s/m]"], rows)
    fx = pathlib.Path(repo_root()) / "tests" / "data" / "watson_invdyn.npz"
    if fx.exists():
        D = np.load(fx)
        d = np.vstack([D[k] for k in D.files])
        k_ray, rms = calibrate_k_vr(d[:, :4], d[:, 4:8], d[:, 8:12], d[:, 12:], P)
        k_aut, _ = calibrate_k_vr(d[:, :4], d[:, 4:8], d[:, 8:12], d[:, 12:], P.replace(friction="author"))
        lines += [
            "",
            f"Fitted to the author's 11 trajectories (v_x row, least squares): the author's model "
            f"structure recovers k_vr = {k_aut:.4e} (published 1.01e-4); our Rayleigh model needs "
            f"k_vr = {k_ray:.3e} to give the author's v_x damping "
            f"({-friction_matrix(P.replace(k_vr=k_ray))[0, 0]:.3f} N s/m; residual RMS {rms:.2e} N).",
        ]
    return lines


def newton_timing(params: CMDParams) -> str:
    """Mean time of one Newton-Raphson solve (a timing: never part of the checked-in report)."""
    from cmd_env.analysis.steady_state import theta_ss

    theta_ss(0.0, 0.5, 0.0, 2.0, params)
    n, t0 = 2000, time.perf_counter()
    for j in range(n):
        theta_ss(0.0, 0.5 + 1e-4 * j, 0.0, 2.0, params)
    us = (time.perf_counter() - t0) / n * 1e6
    return (f"{params.name}: Newton-Raphson f_vy,ss^-1 (scalar path, analytic Jacobian): {us:.1f} us "
            "per solve (mean of 2000)")


NEWTON_LINE = ("- Newton-Raphson f_vy,ss^-1 (scalar path, analytic Jacobian; paper: 'microseconds'): "
               "timed by `benchmarks/bench_newton.py` (p50/p99) and by this command into the "
               "untracked `results/timings/paper_checks.txt`.")


def _progress(msg: str, t0: float) -> None:
    print(f"check-paper: {msg} ({time.perf_counter() - t0:.0f} s elapsed)", file=sys.stderr, flush=True)


def build_report(presets=ALL_PRESETS, baselines: bool = True,
                 timings: list | None = None) -> tuple[str, dict]:
    """``(markdown, summary)``; Newton timings are appended to ``timings`` if given."""
    t0 = time.perf_counter()
    out = [
        "# Paper checks",
        "",
        "Generated by `cmd-bench check-paper` (presets: " + ", ".join(presets)
        + ("" if baselines else "; without the controller reproductions")
        + "). Do not edit by hand.",
        "",
    ]
    summary = {}
    for name in presets:
        _progress(f"preset {name}: eq (78) coefficients", t0)
        P = CMDParams.preset(name)
        out += [f"## Preset `{name}`", "", "### Eq (78) coefficients", ""]
        lines, status = eq78_section(P)
        out += lines
        summary[name] = status
        _progress(f"preset {name}: linearisation and controllability", t0)
        out += ["", "### Linearisation (eq 32) and controllability (Theorem 1)", ""]
        out += linearisation_section(P)
        _progress(f"preset {name}: accessibility (Lie brackets through sympy)", t0)
        out += ["", "### Accessibility (Theorem 2) and feedback-linearisation indices (eqs 45-50)", ""]
        out += accessibility_section(P)
        _progress(f"preset {name}: partial feedback linearisation", t0)
        out += ["", "### Partial feedback linearisation (eqs 51-75)", ""]
        out += pfl_section(P)
        out.append(NEWTON_LINE)
        if timings is not None:
            timings.append(newton_timing(P))
        out.append("")
    _progress("friction against the author's trajectories", t0)
    out += ["## Friction against the author's trajectories", ""]
    out += friction_section()
    out.append("")
    from cmd_env import results_dir
    from cmd_env.reports.figures import NUMBERS_FILE

    numbers = results_dir() / "figures" / NUMBERS_FILE
    if numbers.exists():
        out += ["## Figure reproductions (Figs 3-4)", "", numbers.read_text()]
    else:
        out += ["## Figure reproductions (Figs 3-4)", "", "Run `cmd-bench figures` first.", ""]
    if baselines:
        from cmd_env.reports.baseline_figures import paper_check_rows

        rows = paper_check_rows(progress=lambda n: _progress(f"controller reproductions: simulating {n}", t0))
        out += ["## Controller reproductions (paper preset, analytic model)", ""]
        out += _table(["quantity", "ours", "paper"], rows)
        out.append("")
    _progress("report built", t0)
    return "\n".join(out), summary


def default_out(presets, baselines: bool):
    """The checked-in ``results/paper_checks.md`` for the complete report, else the untracked
    ``results/paper_checks-<presets>[-no-baselines].md``."""
    from cmd_env import results_dir

    if tuple(presets) == ALL_PRESETS and baselines:
        return results_dir() / "paper_checks.md"
    tag = "-".join(presets) + ("" if baselines else "-no-baselines")
    return results_dir() / f"paper_checks-{tag}.md"


def main(argv=None) -> int:
    ap = ArgumentParser(prog="cmd-bench check-paper", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=None,
                    help="output file (default results/paper_checks.md for the complete report, "
                         "results/paper_checks-<selection>.md for a partial one)")
    ap.add_argument("--preset", action="append", choices=list(ALL_PRESETS),
                    help="preset(s) to check (default both)")
    ap.add_argument("--no-baselines", action="store_true",
                    help="skip the controller reproductions (Figs 5-12 numbers)")
    args = ap.parse_args(argv)
    from cmd_env.provenance import write_atomic
    from cmd_env.reports.formatting import write_side_file

    presets = tuple(p for p in ALL_PRESETS if p in (args.preset or ALL_PRESETS))
    baselines = not args.no_baselines
    t0 = time.perf_counter()
    timings: list[str] = []
    text, summary = build_report(presets, baselines, timings=timings)
    out = args.out or default_out(presets, baselines)
    write_atomic(out, text + "\n")
    print(text)
    print(f"\nwrote {out}")
    if args.out is None:
        side = write_side_file(
            "paper_checks" if str(out).endswith("paper_checks.md") else f"paper_checks-{'-'.join(presets)}",
            timings + [f"wall time: {time.perf_counter() - t0:.1f} s"])
        print(f"wrote {side} (timings; untracked)")
    bad = [k for k in REQUIRED_EQ78 if "paper" in summary and not summary["paper"][k]]
    if bad:
        print(f"eq (78) coefficients outside 7 % for the paper preset: {bad}")
        return 1
    return 0
