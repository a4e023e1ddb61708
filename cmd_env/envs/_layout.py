"""The named state of :class:`cmd_env.envs.core.CMDCore`: one table, every reader.

A core keeps its settings and per-env state in two flat buffers, ``W`` (float64) and ``J``
(int64), so that a compiled step takes two arrays instead of thirty (each argument of a
compiled call costs ~0.1 us of numba's argument handling, more than the arithmetic of one
env). Nobody indexes them by hand: the tables below name every field, and

* :func:`unpack_source` generates the compiled ``unpack(W, J) -> (Settings, Work)`` and
  ``record(F, B, J) -> Rec`` that the fused step (:mod:`cmd_env.envs._fused`) starts with, so
  the kernels read ``s.tau_max``, ``w.tau_act[j, i]``, ``rec.reward_terms[j, 0]``;
* :func:`views` and :func:`record_columns` give Python the same fields (numpy views);
* :func:`result_of_source` generates the single env's ``info`` builder from :data:`INFO`,
  :func:`vector_result_source` the vector env's (every entry with its Gymnasium mask).

``Settings`` (scalars: the dimensions, the per-core flags and constants), ``Work`` (arrays:
per-core vectors and per-env state) and ``Rec`` (the columns of one step's records ``F``
(float64) and ``B`` (bool), one row per env, whose columns are the ``info`` entries) are
namedtuples defined here from the tables.
"""

from __future__ import annotations

from collections import namedtuple

from cmd_env.envs.constraints import NAMES as CONSTRAINT_NAMES

NC = len(CONSTRAINT_NAMES)  # constraint slots (the last two, roll and lift-off, MuJoCo only)
REWARD_TERMS = ("alive", "tracking", "effort", "constraint", "fall")

#: dimensions (the head of J): envs, wheels, delay-line length, task observations, tracking
#: errors, rows of Lambda^+ (1, or n with randomisation), observation size, reported R columns
DIMS = ("n", "nw", "nd", "nk", "ne", "nm", "no", "nr")

#: per-core integer settings (J after the dimensions): (name, "b" bool or "i" int, meaning)
FLAGS = (
    ("direct", "b", "torque mode: tau = a tau_max (else u = a scale, tau = Lambda^+ u)"),
    ("clip", "b", "clip the action to [-1, 1] in the step (the w mode clips before its PFL)"),
    ("delay", "i", "actuator delay line length [control periods]"),
    ("max_steps", "i", "truncation after this many periods"),
    ("forced", "b", "accel_mode 'forced': bound v_x_dot - v_y phi_dot (eq 94)"),
    ("measured", "b", "sensor noise or bias: the observation reads the measured state"),
    ("privileged", "b", "append the true state to the observation"),
    ("has_ts", "b", "the reward scales the tracking errors by track_scale"),
    ("track_form", "i", "tracking term: 0 gauss exp(-sum (e/s)^2), 1 l1 1 / (1 + sum |e/s|)"),
    ("substeps", "i", "analytic RK4 steps per control period"),
    ("ncon", "i", "active constraints (4 analytic, 6 MuJoCo)"),
)

#: per-core float settings (the head of W): (name, meaning)
CONSTANTS = (
    ("dt", "control period [s]"),
    ("h", "analytic RK4 step dt / substeps [s]"),
    ("tau_max", "per-wheel torque limit [N m]"),
    ("sat_thr", "saturation test threshold tau_max (1 + 1e-9)"),
    ("lag", "first-order lag factor 1 - exp(-dt / T) (1: none)"),
    ("fall_threshold", "|theta_p| beyond which the robot has fallen [rad]"),
    ("w_alive", "reward weights"),
    ("w_track", ""),
    ("w_effort", ""),
    ("w_constraint", ""),
    ("w_fall", ""),
)

#: per-core arrays and per-env state: (name, buffer "W" or "J", shape in DIMS / numbers)
BLOCKS = (
    ("bounds", "W", (NC,), "constraint bounds (constraints.NAMES order)"),
    ("viol_thr", "W", (NC,), "violation thresholds bounds (1 + 1e-9)"),
    ("v_lim", "W", (4,), "divergence limits of |v_x|, |v_y|, |phi_dot|, |theta_p_dot|"),
    ("track_scale", "W", ("ne",), "reward scales of the tracking errors"),
    ("scale", "W", (3,), "u mode: u = a scale"),
    ("lam_pinv", "W", ("nm", "nw", 3), "Lambda^+ (one row, or one per env)"),
    ("delay_buf", "W", ("n", "nd", "nw"), "delay line of commanded torques"),
    ("tau_act", "W", ("n", "nw"), "applied torques (after delay and lag)"),
    ("t", "W", ("n",), "time at the end of the last step [s]"),
    ("S", "W", (4, "n", 4), "true p, true v, measured p, measured v"),
    ("tobs", "W", ("n", "nk"), "task observation"),
    ("err", "W", ("n", "ne"), "tracking error (SI, true state)"),
    ("offset", "W", ("n", 8), "sensor bias + noise (sensor order)"),
    ("low", "W", ("no",), "observation bounds"),
    ("high", "W", ("no",), ""),
    ("last_obs", "W", ("n", "no"), "last observation (kept by a diverged env)"),
    ("steps", "J", ("n",), "periods since reset"),
    ("tipped", "J", ("n",), "rolled over (MuJoCo)"),
    ("rcols", "J", ("nr",), "columns of the task's R reported in info"),
)

#: one step's record: (name, "F" float or "B" bool, width: 1 = one number per env, or a dim)
RECORD = (
    ("t", "F", 1),
    ("constraint_values", "F", NC),
    ("cost", "F", 1),
    ("reward_terms", "F", len(REWARD_TERMS)),
    ("reward", "F", 1),
    ("cpen", "F", 1),  # mean clipped constraint excess, before its weight
    ("tau_demanded", "F", "nw"),
    ("tau", "F", "nw"),
    ("p", "F", 4),
    ("v", "F", 4),
    ("push", "F", 3),
    ("tracking_error", "F", "ne"),
    ("reference", "F", "nr"),
    ("violations", "B", NC),
    ("tau_saturated", "B", 1),
    ("action_clipped", "B", 1),
    ("fell", "B", 1),
    ("tipped", "B", 1),
    ("diverged", "B", 1),
    ("terminated", "B", 1),
    ("truncated", "B", 1),
    ("tau_bad", "B", 1),  # demanded torque not finite (an overflowing u/w transform): divergence
)

#: the ``info`` dict, in order: (key, record field, names of a dict entry or None)
INFO = (
    ("t", "t", None),
    ("tracking_error", "tracking_error", None),
    ("constraint_values", "constraint_values", CONSTRAINT_NAMES),
    ("violations", "violations", CONSTRAINT_NAMES),
    ("cost", "cost", None),
    ("reward_terms", "reward_terms", REWARD_TERMS),
    ("tau", "tau", None),
    ("tau_demanded", "tau_demanded", None),
    ("tau_saturated", "tau_saturated", None),
    ("action_clipped", "action_clipped", None),
    ("fell", "fell", None),
    ("tipped", "tipped", None),
    ("diverged", "diverged", None),
    ("push", "push", None),
    ("p", "p", None),
    ("v", "v", None),
)

Settings = namedtuple("Settings", DIMS + tuple(f[0] for f in FLAGS) + tuple(c[0] for c in CONSTANTS))
Work = namedtuple("Work", tuple(b[0] for b in BLOCKS))
Rec = namedtuple("Rec", tuple(r[0] for r in RECORD))

_WIDTH = {r[0]: r[2] for r in RECORD}
N_HEAD_J = len(DIMS) + len(FLAGS)
N_HEAD_W = len(CONSTANTS)


def _size(shape, dims):
    s = 1
    for d in shape:
        s *= dims[d] if isinstance(d, str) else d
    return s


def make_workspace(**dims):
    """Zeroed ``(W, J)`` for the dimensions ``dims`` (every name of :data:`DIMS`)."""
    import numpy as np

    nw = N_HEAD_W + sum(_size(s, dims) for _, buf, s, _ in BLOCKS if buf == "W")
    nj = N_HEAD_J + sum(_size(s, dims) for _, buf, s, _ in BLOCKS if buf == "J")
    J = np.zeros(nj, dtype=np.int64)
    J[:len(DIMS)] = [dims[d] for d in DIMS]
    return np.zeros(nw), J


def dims_of(J) -> dict:
    return {d: int(J[i]) for i, d in enumerate(DIMS)}


def set_settings(W, J, **values):
    """Write flags and constants by name."""
    flags = {f[0]: len(DIMS) + i for i, f in enumerate(FLAGS)}
    consts = {c[0]: i for i, c in enumerate(CONSTANTS)}
    for k, v in values.items():
        if k in flags:
            J[flags[k]] = int(v)
        else:
            W[consts[k]] = v


def views(W, J) -> Work:
    """The blocks as numpy views of ``W`` and ``J`` (Python's reading of the table)."""
    dims = dims_of(J)
    o = {"W": N_HEAD_W, "J": N_HEAD_J}
    out = []
    for name, buf, shape, _ in BLOCKS:
        n = _size(shape, dims)
        A = W if buf == "W" else J
        out.append(A[o[buf]:o[buf] + n].reshape(tuple(dims[d] if isinstance(d, str) else d for d in shape)))
        o[buf] += n
    return Work(*out)


def record_columns(dims) -> tuple[dict, int, int]:
    """``({field: (buffer, start, width)}, nf, nb)``: the record's columns (width 1: one column)."""
    o = {"F": 0, "B": 0}
    cols = {}
    for name, buf, width in RECORD:
        k = dims[width] if isinstance(width, str) else width
        cols[name] = (buf, o[buf], k)
        o[buf] += k
    return cols, o["F"], o["B"]


# ----------------------------------------------------------------------------- generated code
def unpack_source() -> str:
    """Compiled ``unpack(W, J)`` and ``record(F, B, J)`` (text for the fused module)."""
    L = ["@jit(inline=True)", "def unpack(W, J):"]
    L.append("    " + ", ".join(DIMS) + " = " + ", ".join(f"J[{i}]" for i in range(len(DIMS))))
    args = list(DIMS)
    for i, (name, kind, _) in enumerate(FLAGS):
        j = len(DIMS) + i
        args.append(f"J[{j}] != 0" if kind == "b" else f"J[{j}]")
    args += [f"W[{i}]" for i in range(len(CONSTANTS))]
    L.append("    s = _L.Settings(" + ", ".join(args) + ")")
    L.append(f"    ow = {N_HEAD_W}")
    L.append(f"    oj = {N_HEAD_J}")
    for name, buf, shape, _ in BLOCKS:
        o = "ow" if buf == "W" else "oj"
        size = " * ".join(str(d) for d in shape)
        shp = "(" + ", ".join(str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"
        if len(shape) == 1:  # (a slice is the block: no reshape, which costs a runtime contiguity check)
            L.append(f"    {name} = {buf}[{o}:{o} + {size}]")
        else:
            L.append(f"    {name} = {buf}[{o}:{o} + {size}].reshape({shp})")
        L.append(f"    {o} += {size}")
    L.append("    return s, _L.Work(" + ", ".join(b[0] for b in BLOCKS) + ")")
    L += ["", "", "@jit(inline=True)", "def record(F, B, J):"]
    L.append("    " + ", ".join(DIMS) + " = " + ", ".join(f"J[{i}]" for i in range(len(DIMS))))
    L.append("    of = 0")
    L.append("    ob = 0")
    for name, buf, width in RECORD:
        o = "of" if buf == "F" else "ob"
        if width == 1:
            L.append(f"    {name} = {buf}[:, {o}]")
        else:
            L.append(f"    {name} = {buf}[:, {o}:{o} + {width}]")
        L.append(f"    {o} += {width}")
    L.append("    return _L.Rec(" + ", ".join(r[0] for r in RECORD) + ")")
    return "\n".join(L) + "\n"


def _nested(field, keys, names):
    """``(name, offset in the field's block)`` of a nested ``info`` dict's entries: its active
    names (``names``, else ``keys``) in their place among all the field's names."""
    full = CONSTRAINT_NAMES if field in ("constraint_values", "violations") else REWARD_TERMS
    return [(nm, full.index(nm)) for nm in names.get(field, keys)]


def result_of_source(cols: dict, names: dict, task_info) -> str:
    """Python source of ``result_of(F, B, obs, i)``: row ``i`` of a step's records as the single
    env's ``(obs, reward, terminated, truncated, info)`` with Python scalars (written out with
    literal columns: the single env's hot path). ``names``: the active names of the dict
    entries; ``task_info``: ``(key, kind, start, stop)`` of the task's R columns in F."""
    def col(field, k=0):
        buf, a, width = cols[field]
        return ("f" if buf == "F" else "b") + f"[{a + k}]"

    def block(field):
        _, a, width = cols[field]
        return f"Fi[{a}:{a + width}]"

    items = []
    for key, field, keys in INFO:
        if keys is not None:
            inner = ", ".join(f"{nm!r}: {col(field, k)}" for nm, k in _nested(field, keys, names))
            items.append(f"{key!r}: {{{inner}}}")
        elif _WIDTH[field] == 1:
            items.append(f"{key!r}: {col(field)}")
        else:
            items.append(f"{key!r}: {block(field)}")
    for key, kind, a, b in task_info:
        items.append(f"{key!r}: Fi[{a}:{b}]" if kind == "f" else f"{key!r}: int(f[{a}])")
    return ("def result_of(F, B, obs, i):\n"
            "    Fi = F[i]\n"
            "    f = Fi.tolist()\n"
            "    b = B[i].tolist()\n"
            "    info = {" + ", ".join(items) + "}\n"
            f"    return obs[i], {col('reward')}, {col('terminated')}, {col('truncated')}, info\n")


def vector_result_source(cols: dict, names: dict, task_info) -> str:
    """Python source of ``vector_result(F, B, obs, m)``: a step's records as the Gymnasium vector
    env's ``(obs, reward, terminated, truncated, info)``, ``info`` with the mask ``m`` under
    ``"_" + key`` beside every key, in nested dicts too -- what ``CMDCore.result`` followed by
    ``cmd_env.envs.vector._mask_info`` gives (tested), in one dict display with literal columns
    (the batched env's hot path: those two walk the table and copy the dicts every step)."""
    def column(field, k=None):
        buf, a, width = cols[field]
        if k is not None:
            return f"{buf}[:, {a + k}]"
        return f"{buf}[:, {a}]" if _WIDTH[field] == 1 else f"{buf}[:, {a}:{a + width}]"

    items = []
    for key, field, keys in INFO:
        if keys is not None:
            inner = ", ".join(f"{nm!r}: {column(field, k)}, {'_' + nm!r}: m" for nm, k in _nested(field, keys, names))
            items.append(f"{key!r}: {{{inner}}}")
        else:
            items.append(f"{key!r}: {column(field)}")
        items.append(f"{'_' + key!r}: m")
    for key, kind, a, b in task_info:
        items.append(f"{key!r}: F[:, {a}:{b}]" if kind == "f" else f"{key!r}: F[:, {a}].astype(np.int64)")
        items.append(f"{'_' + key!r}: m")
    return ("def vector_result(F, B, obs, m):\n"
            "    info = {" + ", ".join(items) + "}\n"
            f"    return obs, {column('reward')}.copy(), {column('terminated')}.copy(), "
            f"{column('truncated')}.copy(), info\n")
