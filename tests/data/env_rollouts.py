"""Seeded random-action rollouts of every built-in task, single and batched (the fixture of
tests/envs/test_kernels.py::test_reference_rollouts).

    python tests/data/env_rollouts.py        # rewrites tests/data/env_rollouts.npz

The fixture was written by this script running on main 6899c7f (the code before the named-state
refactor of issue #9), whose ``robustness.action_delay`` counted control periods: the script
passes the same delays in the unit of the code it runs on (2 periods = 0.02 s at 10 ms, 3
periods = 0.003 s at 1 ms), so both versions run the same scenarios.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).with_suffix(".npz")
TASKS = ("Balance", "BodyVelocity", "InertialVelocity", "Position", "Trajectory")


def _delay(periods: int, dt: float):
    """``periods`` of delay in the unit of the running code (seconds, or periods before #9)."""
    from cmd_env.envs.config import RobustnessConfig

    default = {f.name: f.default for f in dataclasses.fields(RobustnessConfig)}["action_delay"]
    return periods * dt if isinstance(default, float) else periods


def _variants():
    robust = {"sensor_noise": {"theta_p": 0.01, "pose": 0.01, "v_x": 0.02}, "sensor_bias": {"phi_dot": 0.05},
              "push": {"enabled": True, "interval": [0.1, 0.3]}, "actuator_lag": 0.02,
              "action_delay": _delay(2, 0.01), "param_randomization": {"m_p": 0.2, "I_p": 0.1},
              "roller_friction_scale": [0.5, 1.5]}
    return {
        "torque": {"episode_seconds": 0.25},
        "u": {"action_mode": "u"},
        "w": {"action_mode": "w", "episode_seconds": 0.2},
        "robust": {"robustness": robust, "privileged": True, "episode_seconds": 0.3},
        "dt1ms": {"dt": 0.001, "episode_seconds": 0.02, "robustness": {"action_delay": _delay(3, 0.001)},
                  "constraints": {"accel_mode": "forced"}},
    }


def _record(d, prefix, value):
    if isinstance(value, dict):
        for k, v in value.items():
            if not k.startswith("_") and k not in ("final_obs", "final_info"):
                _record(d, f"{prefix}.{k}", v)
    else:
        d.setdefault(prefix, []).append(np.asarray(value))


def _actions(gen, shape, k):
    return gen.uniform(-1.3, 1.3, shape) * (0.3 if k % 25 < 20 else 1.0)


def rollouts(steps: int = 30) -> dict:
    import gymnasium as gym

    import cmd_env.envs  # noqa: F401  (registers the IDs)

    out = {}
    for task in TASKS:
        eid = f"cmd_env/{task}-v0"
        for name, kw in _variants().items():
            d = {}
            env = gym.make(eid, **kw)
            gen = np.random.default_rng(1)
            _record(d, "reset", env.reset(seed=5)[0])
            for k in range(steps):
                obs, r, te, tr, info = env.step(_actions(gen, env.action_space.shape, k).astype(np.float32))
                for key, val in (("obs", obs), ("reward", r), ("terminated", te), ("truncated", tr), ("info", info)):
                    _record(d, key, val)
                if te or tr:
                    _record(d, "reset", env.reset()[0])
            env.close()
            for mode in (("same_step",) if name in ("w", "robust") else ("next_step",)):
                venv = gym.make_vec(eid, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                                    **kw)
                gen = np.random.default_rng(2)
                _record(d, f"{mode}.reset", venv.reset(seed=9)[0])
                for k in range(steps):
                    obs, r, te, tr, info = venv.step(_actions(gen, venv.action_space.shape, k))
                    for key, val in (("obs", obs), ("reward", r), ("terminated", te), ("truncated", tr),
                                     ("info", info)):
                        _record(d, f"{mode}.{key}", val)
                venv.close()
            for key, vals in d.items():
                out[f"{task}/{name}/{key}"] = np.stack(vals) if key.endswith("reset") else np.array(vals)
    return out


if __name__ == "__main__":
    data = rollouts()
    np.savez_compressed(FIXTURE, **data)
    print(f"wrote {FIXTURE} ({len(data)} arrays)")
