"""How hard the paper's yaw-rate law holds its reference against an unmodelled yaw torque.

The body- and inertial-velocity laws drive the yaw rate only through (84)/(98),
``w_2_dot = -K_w2 w_2 + K_phidot (phi_dot_r - phi_dot)(w_bar_2^2 - w_2^2)^2`` (no integral
action), and the PFL makes ``phi_ddot = w_2`` on the model. A constant yaw torque ``d`` the model
does not know adds ``(M^-1)_phiphi d`` to ``phi_ddot``, so in steady state (``w_2`` small)
``K_phidot w_bar_2^4 / K_w2 (phi_dot_r - phi_dot) = -(M^-1)_phiphi d``: the steady yaw rate moves
by ``d (M^-1)_phiphi K_w2 / (K_phidot w_bar_2^4)`` -- ~138 rad/s per N m at Fig 5's lean, i.e.
0.7 rad/s for 5 mN m. That closed form is what makes Figs 5 and 7 sensitive to any model
difference in yaw (docs/mujoco.md "Why Fig 5 and Fig 7 amplify a few mN m")."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import scenarios
from baselines.simulate import simulate
from cmd_env.model import CMDParams
from cmd_env.model._generated import lumped_constants, mass_matrix
from cmd_env.model.kinematics import inverse_kinematics

P = CMDParams.paper()


class _YawTorque:
    """The controller's torques plus wheel torques whose generalised force is a pure yaw torque
    ``d`` (``J^T dtau = (0, 0, d)``, ``sum dtau = 0``: no pitch reaction)."""

    def __init__(self, controller, d):
        J = np.array([inverse_kinematics(e, P) for e in np.eye(3)]).T
        self.c, self.dtau = controller, d * (J @ np.linalg.solve(J.T @ J, np.array([0.0, 0.0, 1.0])))

    def __getattr__(self, name):
        return getattr(self.c, name)

    def control(self, state, reference, t):
        return np.asarray(self.c.control(state, reference, t)) + self.dtau


@pytest.mark.parametrize("d", [0.005, -0.005])
def test_fig5_steady_yaw_rate_moves_by_the_closed_form_per_unmodelled_yaw_torque(d):
    _, s = scenarios.build("fig5", P)
    ref = tuple(s["reference"])
    base = simulate(scenarios.build("fig5", P)[0], P, ref, 30.0)
    pushed = simulate(_YawTorque(scenarios.build("fig5", P)[0], d), P, ref, 30.0)
    g = scenarios.build("fig5", P)[0].gains
    gain = g.K_phidot * g.w_bar_2 ** 4 / g.K_w2  # 0.171 1/s
    M = np.array(mass_matrix(pushed["p"][-1, 3], lumped_constants(P))).reshape(4, 4)
    predicted = d * np.linalg.inv(M)[2, 2] / gain
    shift = pushed["v"][-1, 2] - base["v"][-1, 2]
    assert abs(predicted) > 0.6  # 0.69 rad/s: a 5 mN m torque is 17 % of the yaw drag at 4 rad/s
    assert shift == pytest.approx(predicted, rel=0.1), (shift, predicted)
    np.testing.assert_allclose(pushed["v"][-1, :2], base["v"][-1, :2], atol=0.01)  # only yaw moves
