"""The analytic CMD model: parameters, kinematics, dynamics (eq 26/28), integration.

Numerics on numpy, with numba-compiled kernels (``_fast``: batched RK4 and the state
derivative, used by the envs; an interpreted fallback without numba). The equations of motion
are derived once, symbolically, in ``derivation.py`` (sympy, not imported here) and generated
into ``_generated.py`` by ``scripts/generate_model.py``; everything evaluates that code.
"""

from cmd_env.model.dynamics import (
    coriolis_matrix,
    drift_and_input,
    energy,
    friction_matrix,
    gravity,
    input_matrix,
    inverse_dynamics,
    kinematics_rhs,
    mass_matrix,
    rhs,
    rhs_u,
)
from cmd_env.model.integrate import body_inputs, rk4_integrate, rk4_step, rk4_step_u, rollout
from cmd_env.model.kinematics import (
    body_to_inertial,
    forward_kinematics,
    inertial_to_body,
    inverse_kinematics,
    roller_rates,
)
from cmd_env.model.linear import jacobians, linearize, state_derivative
from cmd_env.model.params import FRICTION_MODELS, CMDParams, CMDParamsBatch

__all__ = [
    "CMDParams",
    "CMDParamsBatch",
    "FRICTION_MODELS",
    "body_inputs",
    "body_to_inertial",
    "coriolis_matrix",
    "drift_and_input",
    "energy",
    "forward_kinematics",
    "friction_matrix",
    "gravity",
    "inertial_to_body",
    "input_matrix",
    "inverse_dynamics",
    "inverse_kinematics",
    "jacobians",
    "kinematics_rhs",
    "linearize",
    "mass_matrix",
    "rhs",
    "rhs_u",
    "rk4_integrate",
    "rk4_step",
    "rk4_step_u",
    "roller_rates",
    "rollout",
    "state_derivative",
]
