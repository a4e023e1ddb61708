"""Position: reach (x_r, y_r, phi_r) waypoints."""

from __future__ import annotations

import math
from dataclasses import dataclass


from cmd_env.envs.config import _Section, _check_range, _pair
from cmd_env.envs.tasks import POS_LIMIT, SegmentedTask, register_task, world_to_body
from cmd_env.envs.rewards import fall_or_roll_over, tracking_reward
from cmd_env.model._fast import jit

POS_MAX = POS_LIMIT
PHI_REF_MAX = 100.0  # rad: the bound of the phi_ref observation (about 16 turns)


@dataclass
class PositionOptions(_Section):
    """Waypoints uniform in the square [-radius, radius]^2 (and absolute heading -- turns
    count -- in [-phi_max, phi_max], phi_max <= 100 rad), each held for a time uniform in
    ``hold_time``."""

    radius: float = 1.5
    phi_max: float = math.pi
    hold_time: tuple = (4.0, 6.0)

    def validate(self, prefix):
        p = prefix + "."
        self.radius = _check_range(p + "radius", self.radius, 0.0, POS_MAX / 2)
        self.phi_max = _check_range(p + "phi_max", self.phi_max, 0.0, PHI_REF_MAX)
        self.hold_time = _pair(p + "hold_time", self.hold_time, 0.0)
        if self.hold_time[0] <= 0:
            from cmd_env.errors import ParameterError

            raise ParameterError(p + "hold_time", self.hold_time, "low > 0 [s]")


class PositionTask(SegmentedTask):
    """Section V-C: point-to-point moves in the inertial frame.

    The heading is absolute, not modulo 2 pi: a target of 6 pi means three turns. The heading
    error ``e_phi = phi_r - phi`` is observed and scored unwrapped (so any target can be
    expressed and reached); observation bounds: ``phi_ref`` +-100 rad, ``e_phi`` +-200 rad.

    Reach waypoints ``(x_r, y_r, phi_r)`` held for a few seconds each (paper section V-C).
    Tracking error ``(x_r - x, y_r - y, phi_r - phi)`` (absolute heading: turns count).
    """

    name = "Position"
    config_name = "position"
    Options = PositionOptions
    obs_spec = (
        ("x_ref", "m", -POS_MAX, POS_MAX),
        ("y_ref", "m", -POS_MAX, POS_MAX),
        ("phi_ref", "rad", -PHI_REF_MAX, PHI_REF_MAX),
        ("e_x_body", "m", -POS_MAX, POS_MAX),
        ("e_y_body", "m", -POS_MAX, POS_MAX),
        ("e_phi", "rad", -2 * PHI_REF_MAX, 2 * PHI_REF_MAX),
    )
    error_spec = (("e_x", "m"), ("e_y", "m"), ("e_phi", "rad"))  # e_phi unwrapped
    # reward: alive + tracking (errors scaled by reward.track_scale) - effort - constraint - fall;
    # terminated on a fall (|theta_p| > fall_threshold) or a roll-over (cmd_env.envs.rewards)
    reward_kernel = tracking_reward
    termination_kernel = fall_or_roll_over

    def __init__(self, n_envs, options, dt, horizon):
        super().__init__(n_envs, options, dt, horizon)
        self._init_segments(options.hold_time[0])

    def reset(self, idx, key):
        o = self.opt
        self._draw_segments(idx, key, 4, o.hold_time, (o.radius, o.radius, o.phi_max))



@jit(inline=True)
def _error(p, ref, q, j):
    """``(x_r - x, y_r - y, phi_r - phi)``, the heading error unwrapped."""
    return ref[j, 0] - p[q, 0], ref[j, 1] - p[q, 1], ref[j, 2] - p[q, 2]


@jit(inline=True)
def observe_error(ref, sel, S, tobs, err):
    ps, pm = S[0], S[2]
    for q in range(ps.shape[0]):
        j = q if sel.shape[0] == 0 else sel[q]
        ex, ey, ephi = _error(pm, ref, q, j)
        bx, by = world_to_body(pm[q, 2], ex, ey)
        for i in range(3):
            tobs[q, i] = ref[j, i]
        tobs[q, 3] = bx
        tobs[q, 4] = by
        tobs[q, 5] = ephi
        err[q, 0], err[q, 1], err[q, 2] = _error(ps, ref, q, j)


PositionTask.kernel = observe_error

register_task(PositionTask)  # defines PositionEnv, PositionVectorEnv; registers cmd_env/Position-v0
