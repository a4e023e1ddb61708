"""Accessibility distributions and feedback-linearisation indices (Theorem 2, eqs 33-50).

The vector fields of the input-affine form (33) are obtained *symbolically from the generated
model kernels*: ``cmd_env.model._generated.instantiate(sympy.sin, sympy.cos)`` instantiates the very
same generated source with sympy functions, so the Lie brackets differentiate the one model
(no second copy of the equations). Parameters are substituted numerically; brackets are
differentiated exactly by sympy and evaluated at sample states with ``lambdify``.

Dimensions are numerical ranks at sample states: columns are normalised and the rank is the
number of singular values above ``tol`` (default 1e-8). The singular values are returned too, so
the gap is visible.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from cmd_env.model.params import CMDParams


@dataclass
class Fields:
    """Lambdified vector fields at a parameter set; each call maps x (8,) -> (8,)."""

    names: list[str]
    funcs: object  # lambdified: x -> list of 8x1 arrays, in the order of ``names``

    def evaluate(self, x) -> dict[str, np.ndarray]:
        vals = self.funcs(np.asarray(x, dtype=float))
        return {n: np.asarray(v, dtype=float).ravel() for n, v in zip(self.names, vals)}


@lru_cache(maxsize=8)
def _fields(params: CMDParams) -> Fields:
    import sympy as sp

    from cmd_env.model import _generated as gen

    K = gen.instantiate(sp.sin, sp.cos)
    X = sp.symbols("x1:9", real=True)
    Xv = sp.Matrix(X)
    k = params.lumped
    vd0 = K["vdot"](X[3], X[4], X[5], X[6], X[7], 0, 0, 0, k)
    kin = [X[4] * sp.cos(X[2]) - X[5] * sp.sin(X[2]), X[4] * sp.sin(X[2]) + X[5] * sp.cos(X[2]), X[6], X[7]]
    f = sp.Matrix(kin + list(vd0))
    g = []
    for j in range(3):
        e = [0, 0, 0]
        e[j] = 1
        vdj = K["vdot"](X[3], X[4], X[5], X[6], X[7], *e, k)
        g.append(sp.Matrix([0, 0, 0, 0] + [vdj[i] - vd0[i] for i in range(4)]))

    def br(a, b):  # [a, b] = (db/dx) a - (da/dx) b   (eq 36)
        return b.jacobian(Xv) * a - a.jacobian(Xv) * b

    fg = [br(f, gj) for gj in g]
    fields = {
        "f": f,
        "g1": g[0],
        "g2": g[1],
        "g3": g[2],
        "[f,g1]": fg[0],
        "[f,g2]": fg[1],
        "[f,g3]": fg[2],
        "[f,[f,g1]]": br(f, fg[0]),
        "[g1,[f,g1]]": br(g[0], fg[0]),
        "[[f,g1],[f,g3]]": br(fg[0], fg[2]),
    }
    names = list(fields)
    funcs = sp.lambdify([X], [fields[n] for n in names], "numpy")
    return Fields(names=names, funcs=funcs)


def _rank(vectors: list[np.ndarray], tol: float):
    A = np.column_stack(vectors)
    norms = np.linalg.norm(A, axis=0)
    A = A[:, norms > 0] / norms[norms > 0]
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > tol)), s


DISTRIBUTIONS = {
    # eq (37)-(41): Delta_1, Delta_2, Delta_3 (= D)
    "Delta_1": ["f", "g1", "g2", "g3"],
    "Delta_2": ["f", "g1", "g2", "g3", "[f,g1]", "[f,g2]", "[f,g3]"],
    "Delta_3": ["f", "g1", "g2", "g3", "[f,g1]", "[f,g2]", "[f,g3]", "[f,[f,g1]]"],
    # eqs (45)-(47)
    "Q_0": ["g1", "g2", "g3"],
    "Q_1": ["g1", "g2", "g3", "[f,g1]", "[f,g2]", "[f,g3]"],
    "Qbar_1": ["g1", "g2", "g3", "[f,g1]", "[f,g2]", "[f,g3]", "[g1,[f,g1]]", "[[f,g1],[f,g3]]"],
}


def sample_states(n: int, seed: int = 0, theta_max: float = 1.2) -> np.ndarray:
    """Random states x = [p, v] (n, 8) with |theta_p| <= theta_max (P(x) invertible there)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 8))
    x[:, 2] = rng.uniform(-np.pi, np.pi, n)
    x[:, 3] = rng.uniform(-theta_max, theta_max, n)
    return x


def distribution_dimensions(params: CMDParams, states, tol: float = 1e-8) -> dict:
    """Dimension of each distribution at each state: ``{name: (dims (n,), min kept sv, max
    dropped sv)}``."""
    F = _fields(params)
    out = {name: ([], [], []) for name in DISTRIBUTIONS}
    for x in np.atleast_2d(states):
        vals = F.evaluate(x)
        for name, members in DISTRIBUTIONS.items():
            r, s = _rank([vals[m] for m in members], tol)
            out[name][0].append(r)
            out[name][1].append(s[r - 1] if r > 0 else np.nan)
            out[name][2].append(s[r] if r < len(s) else 0.0)
    return {k: (np.array(a), float(np.min(b)), float(np.max(c))) for k, (a, b, c) in out.items()}


def linearisation_indices(dims: dict) -> dict:
    """The sequence r_i (eqs 48-49), indices k*_i (50) and n_lambda from distribution dims.

    ``dims`` maps Q_0, Q_1, Qbar_1 to integer dimensions at one state. Q_2 contains Qbar_1, so
    when Qbar_1 is full (n = 8) dim Q_2 = 8 and the sequence stops.
    """
    n = 8
    q0, q1, qb1 = dims["Q_0"], dims["Q_1"], dims["Qbar_1"]
    if qb1 != n:
        raise ValueError(f"Qbar_1 has dimension {qb1} < {n}: more brackets needed")
    r = [q0, q1 - q0, n - qb1]  # Qbar_0 = Q_0 (involutive, [g_i, g_j] = 0)
    kstar = [sum(1 for rj in r if rj >= i) for i in range(1, 5)]
    return {"r": tuple(r), "k_star": tuple(kstar), "n_lambda": sum(kstar[:3])}
