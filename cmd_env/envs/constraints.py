"""The constraint spec of an environment: the one set of limits every layer reads.

Every env carries one :class:`ConstraintSpec` (``env.unwrapped.constraint_spec``; also
``.constraint_spec`` of the batched ``VectorEnv`` and the SB3 ``VecEnv``) built from its
``constraints`` configuration section. Controllers and the evaluation harness configure
themselves from it instead of keeping a second set of numbers.

The default limits live here and only here (the paper's Fig. 5 values):

=================  ==========  ========================================================
key                default     constraint value reported in ``info["constraint_values"]``
=================  ==========  ========================================================
``theta_p``        0.6 rad     ``|theta_p|`` at the end of the step
``v_x_dot``        2 m/s^2     ``|v_x_dot|`` (``accel_mode="total"``, eq 81) or
                               ``|v_x_dot - v_y phi_dot|`` (``"forced"``, eq 94) at the end
                               of the step, from the backend's state derivative
``phi_ddot``       4 rad/s^2   ``|phi_ddot|`` at the end of the step (state derivative)
``tau``            tau_max     ``max_i |tau_i|`` of the demanded wheel torques [N m]
``roll``           0.1 rad     MuJoCo only: ``|roll|``, the tilt of the axle out of the
                               floor plane (the analytic model has no roll)
``lift_off``       0 N         MuJoCo only: the smallest wheel normal force [N] (sum of the
                               wheel's roller--floor contact normal forces, from MuJoCo's
                               contacts); violated when ``<= normal_force_min``
=================  ==========  ========================================================

Every constraint but ``lift_off`` is violated when its value exceeds its bound (by more
than a relative 1e-9); ``lift_off`` is a lower bound (a wheel whose normal force drops to
``normal_force_min`` or below has lifted off the floor).

Accelerations come from the backend's state derivative at the end of the control period
(analytic: the model's ``v_dot`` under the applied torque; MuJoCo: ``qacc`` of the free joint
after ``mj_forward``, mapped to the body frame), not from finite differences over the
period, so the same trajectory gives the same constraint figures at any control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: default bounds (paper Fig. 5 for the first three) -- the one definition in the package
THETA_P = 0.6  # rad
V_X_DOT = 2.0  # m/s^2
PHI_DDOT = 4.0  # rad/s^2
ROLL = 0.1  # rad (MuJoCo; the robot counts as tipped over at 0.2 rad)
NORMAL_FORCE_MIN = 0.0  # N (MuJoCo)

#: constraint keys in ``info["constraint_values"]`` order; the last two on MuJoCo only
NAMES = ("theta_p", "v_x_dot", "phi_ddot", "tau", "roll", "lift_off")
N_COMMON = 4
LOWER_BOUNDS = ("lift_off",)  # violated at or below the bound; the others above it


@dataclass(frozen=True)
class ConstraintSpec:
    """The active constraint bounds of one env (SI units).

    ``theta_p`` [rad] (paper theta_bar_p), ``v_x_dot`` [m/s^2] (w_bar_1), ``phi_ddot``
    [rad/s^2] (w_bar_2), ``tau`` [N m] per-wheel torque limit; MuJoCo only (None on the
    analytic backend): ``roll`` [rad] and ``normal_force_min`` [N] (wheel lift-off).
    ``accel_mode`` says which acceleration ``v_x_dot`` bounds ("total" or "forced").
    """

    theta_p: float = THETA_P
    v_x_dot: float = V_X_DOT
    phi_ddot: float = PHI_DDOT
    tau: float = 1.0
    roll: float | None = None
    normal_force_min: float | None = None
    accel_mode: str = "total"

    def bounds(self) -> dict[str, float]:
        """The active bounds keyed like ``info["constraint_values"]`` / ``info["violations"]``."""
        out = {"theta_p": self.theta_p, "v_x_dot": self.v_x_dot, "phi_ddot": self.phi_ddot, "tau": self.tau}
        if self.roll is not None:
            out["roll"] = self.roll
        if self.normal_force_min is not None:
            out["lift_off"] = self.normal_force_min
        return out

    @property
    def names(self) -> tuple[str, ...]:
        """The active constraint keys, in ``info`` order."""
        return tuple(self.bounds())

    def violated(self, name: str, value: float) -> bool:
        """Whether ``value`` of constraint ``name`` violates its bound (the env's own test)."""
        b = self.bounds()[name]
        if name in LOWER_BOUNDS:
            return not value > b
        return not value <= b * (1 + 1e-9) or math.isnan(value)
