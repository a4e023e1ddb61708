"""Performance limits of causal tracking on the body-velocity task (``cmd-bench limits``).

What tracking score can *any* controller reach on a suite's BodyVelocity scenarios while it
holds the acceleration bounds? Each error axis has its own limit, and the score is a mean of
per-axis RMS / scale, so the limits add up axis by axis:

* ``v_x`` and ``phi_dot`` are driven directly (no lean; the paper's PFL outputs), but the
  constraint spec bounds their rates: ``|v_x_dot| <= w_bar_1``, ``|phi_ddot| <= w_bar_2``. A
  causal controller (it sees the current reference only, as every entry's observation does)
  that has settled on the previous reference when the reference steps by ``d`` cannot close the
  error faster than the bound: ``|e(t)| >= max(0, |d| - w_bar (t - t_step))`` at every instant,
  sampled or not. :func:`rate_limited_rms` is the RMS of that rate-limited follower on the
  suite's grid (the greedy follower; exact).
* ``v_y`` (across the axle) is reached only through the lean: the transfer from the PFL input
  ``u_2`` to ``v_y`` of the model linearised upright at rest has a right-half-plane zero ``z``
  (:func:`vy_rhp_zero`; 6.33 rad/s for the paper robot). A plant with one real RHP zero ``z``
  cannot track a step of size ``d`` with an integral square error below ``2 d^2 / z`` (the
  classical limit of Qiu and Davison, *Automatica* 29(2), 1993, reached by the all-pass
  closed loop ``(z - s) / (z + s)``, i.e. ``e(t) = 2 d e^{-z t}``; input bounds only raise it).
  :func:`nmp_step_ise`.

Assumptions (also printed by the command): each reference step finds the controller settled
on the previous reference (steps 2-4 s apart; the suite's entries settle well within that);
the ``v_y`` limit is that of the linearised model at rest (the couplings at speed are
neglected) and of the continuous-time error (the harness samples it every 10 ms; an entry can
only game the samples within its torque bound); a push or an initial tilt only adds error,
so their scenarios get the reference-step part alone. The estimate is therefore not a proof for
every trajectory, but it is what the constrained MPC reaches (the docs' comparison: within 2-6 %
per scenario), and it says where a target lies relative to what causality and the bounds allow.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from cmd_env.errors import ParameterError

#: state indices of (theta_p, v_y, theta_p_dot) in the model's x = (p, v) and the u_2 column
_VY_STATES = (3, 5, 7)
_U2 = 1


def rate_limited_rms(r, x0: float, rate: float, grid_dt: float) -> float:
    """RMS over the samples of ``r - x`` for the fastest causal follower ``x`` of reference
    samples ``r`` (``r[k]`` at ``t = (k + 1) grid_dt``) with ``|x_dot| <= rate``, from ``x0``."""
    if not (rate > 0 and math.isfinite(rate)):
        raise ParameterError("rate", rate, "a positive finite bound")
    if not grid_dt > 0:
        raise ParameterError("grid_dt", grid_dt, "> 0")
    r = np.asarray(r, dtype=float)
    step = rate * grid_dt
    x, sq = float(x0), 0.0
    for rk in r:
        x += min(max(rk - x, -step), step)
        sq += (rk - x) ** 2
    return math.sqrt(sq / len(r)) if len(r) else 0.0


def vy_rhp_zero(params) -> float:
    """The right-half-plane zero [rad/s] of ``u_2 -> v_y`` of the model linearised upright at rest
    (:func:`cmd_env.model.linearize`; the (theta_p, v_y, theta_p_dot) block, which ``u_1`` and
    ``u_3`` do not reach there)."""
    from cmd_env.model.linear import linearize

    A8, B8 = linearize(params)
    ix = list(_VY_STATES)
    A = A8[np.ix_(ix, ix)]
    b = B8[ix, _U2]
    rest = [i for i in range(8) if i not in ix]
    if np.abs(A8[np.ix_(ix, rest)]).max() > 1e-12 or np.abs(np.delete(B8[ix], _U2, axis=1)).max() > 1e-12:
        raise ValueError("the (theta_p, v_y, theta_p_dot) block is not decoupled at rest for these parameters")
    # invariant zeros of (A, b, c = e_{v_y}, 0): finite generalised eigenvalues of the Rosenbrock pencil
    from scipy.linalg import eig

    c = np.zeros((1, 3))
    c[0, 1] = 1.0
    M = np.block([[A, b[:, None]], [c, np.zeros((1, 1))]])
    N = np.zeros((4, 4))
    N[:3, :3] = np.eye(3)
    w = eig(M, N, right=False)
    zeros = w[np.isfinite(w)]
    rhp = [float(z.real) for z in zeros if z.real > 1e-9 and abs(z.imag) < 1e-9]
    if len(rhp) != 1:
        raise ValueError(f"expected one real RHP zero of u_2 -> v_y, found {zeros}")
    return rhp[0]


def nmp_step_ise(d: float, z: float) -> float:
    """The least integral square error [(unit)^2 s] of tracking a step of size ``d`` with a plant
    whose only RHP zero is ``z`` (module doc): ``2 d^2 / z``."""
    if not z > 0:
        raise ParameterError("z", z, "a right-half-plane zero > 0")
    return 2.0 * d * d / z


def body_velocity_limits(suite, params=None, bound_scale: float = 1.0, constraints=None) -> list[dict]:
    """Per scenario of ``suite``'s BodyVelocity task: the per-axis limits and their score (module doc).

    ``constraints``: the bounds (default: the envs' :class:`~cmd_env.envs.constraints.ConstraintSpec`
    defaults, as the suite's BodyVelocity scenarios use them), scaled by ``bound_scale`` (e.g. an
    entry's worst violation, to ask what is reachable at that margin)."""
    from cmd_env.envs.constraints import ConstraintSpec
    from cmd_env.model import CMDParams

    if not (0 < bound_scale <= 10):
        raise ParameterError("bound_scale", bound_scale, "(0, 10]")
    ts = suite.task("BodyVelocity")
    spec = constraints or ConstraintSpec()
    P = params or CMDParams.paper()
    z = vy_rhp_zero(P)
    scale = np.asarray(ts.tracking_scale, dtype=float)
    out = []
    for sc in ts.scenarios:
        if "constraints" in (sc.env or {}):
            raise ParameterError("scenario", sc.id, "a scenario with the default constraint spec (its env sets constraints)")
        n = int(round(sc.duration / suite.grid_dt))
        t = np.arange(1, n + 1) * suite.grid_dt
        r = sc.reference_at(t)
        v0 = np.zeros(4) if sc.init_v is None else np.asarray(sc.init_v, dtype=float)
        e_vx = rate_limited_rms(r[:, 0], v0[0], spec.v_x_dot * bound_scale, suite.grid_dt)
        e_phi = rate_limited_rms(r[:, 2], v0[2], spec.phi_ddot * bound_scale, suite.grid_dt)
        steps = np.diff(np.concatenate([[v0[1]], r[:, 1]]))
        e_vy = math.sqrt(sum(nmp_step_ise(d, z) for d in steps if d != 0) / sc.duration)
        rms = np.array([e_vx, e_vy, e_phi])
        out.append({"id": sc.id, "rms": [float(x) for x in rms], "score": float(np.mean(rms / scale)), "z": z})
    return out


def _iqm(x) -> float:
    from cmd_env.evaluation.aggregate import iqm

    return float(iqm(np.asarray(x, dtype=float)))


def _parser():
    ap = argparse.ArgumentParser(prog="cmd-bench limits", description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", default="standard", help="suite name or path (its BodyVelocity task)")
    ap.add_argument("--bound-scale", type=float, default=1.0,
                    help="scale the acceleration bounds (e.g. 0.781: backstepping's worst violation)")
    ap.add_argument("--compare", nargs="*", default=[], metavar="RUN_DIR",
                    help="result directories (cmd-bench eval output) to list beside the limits")
    return ap


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    from cmd_env.evaluation import suites as S

    suite = S.load(a.suite)
    rows = body_velocity_limits(suite, bound_scale=a.bound_scale)
    runs = {}
    for d in a.compare:
        f = Path(d) / "result.json"
        if not f.is_file():
            raise ParameterError("--compare", d, "a run directory holding result.json")
        res = json.loads(f.read_text())
        if res.get("task") != "BodyVelocity":
            raise ParameterError("--compare", d, "a BodyVelocity run")
        by = {}
        for s in res["scenarios"]:
            by.setdefault(s["id"], []).append(s["metrics"]["tracking_score"])
        runs[res["entry"]["name"]] = {k: float(np.mean(v)) for k, v in by.items()}
    z = rows[0]["z"] if rows else float("nan")
    print(f"BodyVelocity tracking limits, suite {suite.name} v{suite.version}; bounds x {a.bound_scale:g}; "
          f"v_y RHP zero z = {z:.3f} rad/s")
    head = "| scenario | limit: score | v_x RMS | v_y RMS | phi_dot RMS |" + "".join(f" `{n}` |" for n in runs)
    print(head)
    print("|---" * (5 + len(runs)) + "|")
    for r in rows:
        extra = "".join(f" {runs[n].get(r['id'], float('nan')):.3f} |" for n in runs)
        print(f"| {r['id']} | {r['score']:.3f} | {r['rms'][0]:.4f} | {r['rms'][1]:.4f} | {r['rms'][2]:.4f} |{extra}")
    lim = _iqm([r["score"] for r in rows])
    extra = "".join(f" {_iqm([runs[n][r['id']] for r in rows if r['id'] in runs[n]]):.3f} |" for n in runs)
    print(f"| **IQM** | **{lim:.3f}** | | | |{extra}")
    print("Assumptions: each reference step finds the controller settled and unaware of the next; v_y limit of the "
          "linearised model at rest (2 d^2 / z per step); v_x, phi_dot: the fastest follower within the bounds "
          "(cmd_env/analysis/limits.py).")
    return 0
