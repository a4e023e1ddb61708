"""Partial feedback linearisation (paper section IV): ``w -> u -> tau`` on top of the model.

See :mod:`cmd_env.pfl.core` (batched numpy, the paper's ``P^-1`` route) and
:mod:`cmd_env.pfl.scalar` (the single-state fast path used by controllers).
"""

from cmd_env.pfl.core import (
    RCOND,
    PFLTerms,
    SingularityError,
    closed_loop_rhs,
    f_vy,
    g_tilde6,
    input_transform,
    inverse_state_transform,
    pfl_terms,
    pfl_u,
    singular_pitch,
    state_transform,
    u_to_tau,
    w_to_tau,
)
from cmd_env.pfl.scalar import ScalarPFL, scalar_pfl

__all__ = [
    "RCOND",
    "PFLTerms",
    "ScalarPFL",
    "SingularityError",
    "closed_loop_rhs",
    "f_vy",
    "g_tilde6",
    "input_transform",
    "inverse_state_transform",
    "pfl_terms",
    "pfl_u",
    "scalar_pfl",
    "singular_pitch",
    "state_transform",
    "u_to_tau",
    "w_to_tau",
]
