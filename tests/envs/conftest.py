"""Shared fixtures of the env tests."""

import pytest


@pytest.fixture
def robust():
    """Every robustness option on (so the per-env random streams are compared too)."""
    return dict(
        sensor_noise={"theta_p": 0.01, "theta_p_dot": 0.05, "v_x": 0.02, "pose": 0.01},
        sensor_bias={"phi_dot": 0.05, "v_y": 0.01},
        param_randomization={"m_p": 0.2, "h": 0.1, "r_w": 0.05, "I_p": 0.1},
        roller_friction_scale=[0.5, 2.0],
        action_delay=0.01,  # [s]: one period at the default 10 ms
        actuator_lag=0.02,
        push={"enabled": True, "interval": [0.1, 0.3]},
    )
