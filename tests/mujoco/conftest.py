import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest


@pytest.fixture(scope="session")
def moving_model():
    """``moving_model(**options)``: a ``MujocoCMD`` (paper preset) after 0.1 s of seeded random
    torques, the pendulum held upright, from a moving, turning state -- the shared start of the
    option tests (centred wheel, jointless rollers)."""
    from cmd_env.model import CMDParams
    from cmd_env.mujoco import MujocoCMD
    from cmd_env.mujoco.checks import hold_upright

    def make(**options):
        P = CMDParams.paper()
        s = MujocoCMD(P, **options)
        s.set_state(np.zeros(4), np.array([0.6, -0.4, 2.0, 0.0]))
        rng = np.random.default_rng(3)
        for _ in range(10):
            hold_upright(s)
            s.step(rng.uniform(-0.2, 0.2, P.n_w), 10)
        return s

    return make
