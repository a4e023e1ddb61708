"""The envs' MuJoCo timestep (cmd_env.mujoco.batch.env_timestep): 2 ms where the control period
is a multiple of it, else the benchmark model's own 1 ms; the evaluation harness scores every
entry on the 1 ms model (docs/mujoco.md "The envs' 2 ms timestep")."""

from __future__ import annotations

import gymnasium as gym
import pytest

import cmd_env.envs  # noqa: F401
from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.mujoco.batch import MujocoBatch, env_options, env_timestep

P = CMDParams.paper()


@pytest.mark.parametrize("dt, step", [(0.01, 0.002), (0.02, 0.002), (0.002, 0.002), (0.001, 0.001),
                                      (0.003, 0.001), (0.005, 0.001)])
def test_env_timestep_is_2_ms_where_the_period_allows(dt, step):
    assert env_timestep(dt) == step
    b = MujocoBatch(P, 1, dt)
    assert b.sims[0].dt == step and b.n_sub == round(dt / step) and b.options["timestep"] == step
    b.close()


def test_an_explicit_timestep_wins_and_a_bad_period_is_refused():
    assert env_options(0.01, {"timestep": 0.001})["timestep"] == 0.001
    b = MujocoBatch(P, 1, 0.01, options={"timestep": 0.0005})
    assert b.n_sub == 20
    b.close()
    with pytest.raises(ParameterError, match="dt.*multiple of the MuJoCo timestep 0.001"):
        MujocoBatch(P, 1, 0.0015)
    with pytest.raises(ParameterError, match="mujoco"):
        env_options(0.01, "fast")


def test_the_mujoco_env_steps_2_ms_and_the_harness_env_1_ms():
    from cmd_env.evaluation.runner import make_env

    env = gym.make("cmd_env/BodyVelocity-MuJoCo-v0", disable_env_checker=True)
    assert env.unwrapped.core.backend.sims[0].dt == 0.002 and env.unwrapped.core.backend.n_sub == 5
    env.close()
    ev = make_env("BodyVelocity", "mujoco", 0.01, 1.0)
    assert ev.unwrapped.core.backend.sims[0].dt == 0.001 and ev.unwrapped.core.backend.n_sub == 10
    ev.close()
    fast = make_env("BodyVelocity", "mujoco", 0.0005, 1.0)  # an entry faster than 1 ms: its own period
    assert fast.unwrapped.core.backend.sims[0].dt == 0.0005
    fast.close()
