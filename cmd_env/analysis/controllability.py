"""Linear controllability at the equilibria (Theorem 1, eqs 30-32)."""

from __future__ import annotations

import numpy as np

from cmd_env.model.linear import linearize
from cmd_env.model.params import CMDParams


def kalman_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """C_o = [B, AB, ..., A^(n-1) B] (eq 30)."""
    n = A.shape[0]
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def kalman_rank(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> int:
    """Rank of C_o, with each column scaled to unit norm (the blocks differ by orders of
    magnitude) and a relative singular-value tolerance."""
    C = kalman_matrix(A, B)
    norms = np.linalg.norm(C, axis=0)
    C = C[:, norms > 0] / norms[norms > 0]
    s = np.linalg.svd(C, compute_uv=False)
    return int(np.sum(s > tol * s[0]))


def pbh_rank_deficiency(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> int:
    """Number of uncontrollable modes by the Popov-Belevitch-Hautus test (a second route):
    sum over distinct eigenvalues of ``n - rank [A - lambda I, B]``."""
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    distinct: list[complex] = []
    for lam in eig:
        if all(abs(lam - m) > 1e-7 for m in distinct):
            distinct.append(lam)
    deficiency = 0
    for lam in distinct:
        Mx = np.hstack([A - lam * np.eye(n), B])
        s = np.linalg.svd(Mx, compute_uv=False)
        deficiency += n - int(np.sum(s > tol * max(s[0], 1.0)))
    return deficiency


def omniwheel_variant(params: CMDParams) -> CMDParams:
    """The same robot on omni wheels (alpha_i = pi/2: rollers in the wheel plane, cot = 0).

    No wheel torque can then push along b_x (Lambda's first row vanishes) and no coupling
    through cot(alpha) remains: the (x, v_x) pair is not controllable. A two-wheeled inverted
    pendulum on the plane has the same linear structure with lateral motion locked.
    """
    return params.replace(alpha=tuple(np.pi / 2 for _ in params.alpha), omniwheel_ok=True)


def controllability_report(params: CMDParams) -> dict:
    A, B = linearize(params)
    A_down, _ = linearize(params, theta_p=np.pi)
    # inputs are the wheel torques: B_tau = B_u Lambda (range(Lambda) = R^3 for a CMD, a plane
    # for omni wheels)
    Po = omniwheel_variant(params)
    A_o, B_uo = linearize(Po)
    B_o = B_uo @ Po.Lambda
    return {
        "eigenvalues_upright": np.linalg.eigvals(A),
        "eigenvalues_hanging": np.linalg.eigvals(A_down),
        "kalman_rank": kalman_rank(A, B @ params.Lambda),
        "pbh_uncontrollable_modes": pbh_rank_deficiency(A, B @ params.Lambda),
        "kalman_rank_omniwheel": kalman_rank(A_o, B_o),
        "pbh_uncontrollable_modes_omniwheel": pbh_rank_deficiency(A_o, B_o),
        "A": A,
        "B": B,
    }
