"""Score a recorded log (a real robot, the hardware adapter, any simulator) with the same metrics.

Format ``cmd-bench-log/1`` (CSV, UTF-8)::

    # format: cmd-bench-log/1
    # task: BodyVelocity            (Balance, BodyVelocity, InertialVelocity, Position)
    # dt: 0.005                     (row period [s])
    # n_w: 4
    # env_id / entry / backend / params: optional (params: a preset name, default "paper")
    t,x,y,phi,theta_p,v_x,v_y,phi_dot,theta_p_dot,ref_0,ref_1,ref_2,tau_0,...,tau_{n_w-1}
    0.005,...

One row per control period, ``t`` at the end of the period, the (true or estimated) state, the
task's reference triple (body velocity, inertial velocity or pose; zeros for Balance) and the
applied wheel torques [N m].

The tracking error is the task's (as the env defines it: ``reference - tracked quantity``;
headings unwrapped). The constraint values are the env's definitions, evaluated from the
logged state: ``|theta_p|``; ``|v_x_dot|`` and ``|phi_ddot|`` from the model's state derivative
:func:`cmd_env.model.rhs` at the logged state and torque (the same definition the analytic
backend uses: a log has no accelerometer-grade body accelerations; with the env's
``accel_mode="forced"`` the forced acceleration ``v_x_dot - v_y phi_dot`` of eq 94);
``max_i |tau_i|``. Bounds: the task env's constraint spec (defaults). Rows are sampled on the
suite grid as a run would be; a log that ends before its scenario's duration is scored as it
is (its duration is the log's).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from cmd_env.errors import ParameterError

FORMAT = "cmd-bench-log/1"
STATE = ("x", "y", "phi", "theta_p", "v_x", "v_y", "phi_dot", "theta_p_dot")


def read_log(path):
    """``(meta dict, columns dict name -> array)`` of a log file; typed errors name the problem."""
    p = Path(path)
    if not p.exists():
        raise ParameterError("log", str(p), "an existing log file (CSV, format cmd-bench-log/1)")
    meta, lines = {}, []
    with open(p, newline="", encoding="utf-8") as f:
        for line in f:
            if line.startswith("#"):
                if ":" in line:
                    k, v = line[1:].split(":", 1)
                    meta[k.strip()] = v.strip()
            elif line.strip():
                lines.append(line)
    if meta.get("format") != FORMAT:
        raise ParameterError(f"{p.name}: format", meta.get("format"), f"'{FORMAT}' in a '# format:' line")
    for key in ("task", "dt", "n_w"):
        if key not in meta:
            raise ParameterError(f"{p.name}: {key}", None, f"a '# {key}: ...' metadata line")
    try:
        dt = float(meta["dt"])
        n_w = int(meta["n_w"])
    except ValueError:
        raise ParameterError(f"{p.name}: dt/n_w", (meta["dt"], meta["n_w"]), "a number and an integer") from None
    if not (dt > 0 and math.isfinite(dt)) or n_w < 3:
        raise ParameterError(f"{p.name}: dt/n_w", (dt, n_w), "dt > 0 s, n_w >= 3")
    rows = list(csv.reader(lines))
    if not rows:
        raise ParameterError(f"{p.name}: header", None, "a header row and at least one data row")
    header = [h.strip() for h in rows[0]]
    want = ["t", *STATE, "ref_0", "ref_1", "ref_2", *(f"tau_{i}" for i in range(n_w))]
    if header != want:
        raise ParameterError(f"{p.name}: header", ",".join(header), ",".join(want))
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float)
    except ValueError as e:
        raise ParameterError(f"{p.name}: rows", "non-numeric", f"numbers ({e})") from None
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != len(want):
        raise ParameterError(f"{p.name}: rows", f"shape {data.shape}", f"(n >= 1, {len(want)})")
    if not np.isfinite(data).all():
        bad = np.argwhere(~np.isfinite(data))[0]
        raise ParameterError(f"{p.name}: row {bad[0] + 1} column {want[bad[1]]}", data[tuple(bad)], "a finite number")
    meta["dt"], meta["n_w"] = dt, n_w
    return meta, {c: data[:, i] for i, c in enumerate(want)}


def tracking_error(task: str, cols: dict) -> np.ndarray:
    from cmd_env.model.kinematics import body_to_inertial

    r = np.stack([cols["ref_0"], cols["ref_1"], cols["ref_2"]], axis=1)
    if task == "BodyVelocity":
        return r - np.stack([cols["v_x"], cols["v_y"], cols["phi_dot"]], axis=1)
    if task == "InertialVelocity":
        xd, yd = body_to_inertial(cols["phi"], cols["v_x"], cols["v_y"])
        return r - np.stack([xd, yd, cols["phi_dot"]], axis=1)
    if task == "Position":
        return r - np.stack([cols["x"], cols["y"], cols["phi"]], axis=1)
    if task == "Balance":
        return np.stack([-cols["x"], -cols["y"], -cols["phi"], cols["theta_p"]], axis=1)
    raise ParameterError("task", task, "Balance, BodyVelocity, InertialVelocity or Position")


def score_log(path, suite=None, tracking_scale=None, grid_dt: float | None = None) -> dict:
    """The scenario record (``{"id", "seed", "metrics"}``) of a log; ``suite`` (a Suite or name)
    supplies the task's tracking scale and the grid (default: the ``standard`` suite's)."""
    from cmd_env.evaluation.entries import constraint_bounds
    from cmd_env.evaluation.runner import make_env, score_samples
    from cmd_env.evaluation.suites import Scenario, load
    from cmd_env.model import CMDParams, rhs

    meta, cols = read_log(path)
    task, dt = meta["task"], meta["dt"]
    if suite is None or isinstance(suite, str):
        suite = load(suite or "standard")
    ts = suite.task(task)
    scale = tracking_scale or ts.tracking_scale
    grid = grid_dt or suite.grid_dt
    t = cols["t"]
    stride = int(round(grid / dt))
    if stride < 1 or abs(stride * dt - grid) > 1e-9 * grid:
        raise ParameterError("grid_dt", grid, f"a multiple of the log's period {dt} s")
    params = CMDParams.preset(meta.get("params", "paper"))
    if params.n_w != meta["n_w"]:
        raise ParameterError("n_w", meta["n_w"], f"{params.n_w} (the {params.name} preset's wheels)")
    n = len(t) // stride * stride
    duration = round(n * dt, 9)
    env = make_env(task, "analytic", dt, duration)
    try:
        bounds = constraint_bounds(env)
        forced = env.unwrapped.constraint_spec.accel_mode == "forced"
    finally:
        env.close()
    p = np.stack([cols[c] for c in STATE[:4]], axis=1)
    v = np.stack([cols[c] for c in STATE[4:]], axis=1)
    tau = np.stack([cols[f"tau_{i}"] for i in range(params.n_w)], axis=1)
    _, vdot = rhs(p, v, tau, params)
    vxd = vdot[:, 0] - (v[:, 1] * v[:, 2] if forced else 0.0)
    values = {"theta_p": np.abs(p[:, 3]), "v_x_dot": np.abs(vxd), "phi_ddot": np.abs(vdot[:, 2]),
              "tau": np.max(np.abs(tau), axis=1)}
    names = [c for c in values if c in bounds]
    err = tracking_error(task, cols)
    ref = np.stack([cols["ref_0"], cols["ref_1"], cols["ref_2"]], axis=1)
    sel = np.arange(stride - 1, n, stride)
    scen = Scenario(id=Path(path).stem, task=task, duration=duration, seed=0)
    return score_samples(scen, t[sel], list(err[sel]), list(ref[sel]),
                         [[values[c][i] for c in names] for i in sel], {c: bounds[c] for c in names},
                         list(tau[sel]), grid, scale)


def write_log(path, task: str, dt: float, t, p, v, ref, tau, **meta) -> Path:
    """Write a log in this format (atomically): ``p``, ``v`` (n, 4), ``ref`` (n, 3), ``tau`` (n, n_w)."""
    import io

    from cmd_env.provenance import write_atomic

    tau = np.asarray(tau, dtype=float)
    n_w = tau.shape[1]
    buf = io.StringIO()
    buf.write(f"# format: {FORMAT}\n# task: {task}\n# dt: {dt!r}\n# n_w: {n_w}\n")
    for k in sorted(meta):
        buf.write(f"# {k}: {meta[k]}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", *STATE, "ref_0", "ref_1", "ref_2", *(f"tau_{i}" for i in range(n_w))])
    data = np.column_stack([np.asarray(t, float), np.asarray(p, float), np.asarray(v, float),
                            np.asarray(ref, float), tau])
    for row in data:
        w.writerow([repr(float(x)) for x in row])
    return write_atomic(path, buf.getvalue())
