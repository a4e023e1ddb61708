"""Rendering: an MP4 of a short rollout, and a clear message when no GL backend loads."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cmd_env.model.params import CMDParams
from cmd_env.mujoco import MujocoCMD
from cmd_env.mujoco.render import RenderUnavailableError, make_renderer, render_rollout, scenario_controller

ROOT = Path(__file__).resolve().parents[2]


def _renderer_or_skip(model):
    try:
        return make_renderer(model, 64, 48)
    except RenderUnavailableError as exc:  # reported as a skip, never as a pass
        pytest.skip(f"no offscreen GL here: {exc}")


def test_render_rollout_writes_an_mp4_with_moving_frames(tmp_path):
    import imageio_ffmpeg

    prm = CMDParams.paper()
    sim = MujocoCMD(prm, n_rollers=8)
    _renderer_or_skip(sim.model).close()
    sim.set_state(np.array([0, 0, 0, 0.05]), np.zeros(4))
    out = render_rollout(sim, scenario_controller("strafe", prm), 0.6, tmp_path / "v.mp4",
                         fps=20, width=160, height=120)
    gen = imageio_ffmpeg.read_frames(str(out))  # (imageio's v2 reader raises MemoryError here)
    w, h = next(gen)["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    assert len(frames) >= 10
    assert frames[0].shape == (120, 160, 3)
    diff = np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean()
    assert diff > 0.5  # the scene changed (robot moved, trace grew)


def test_render_frame_helper(tmp_path):
    sim = MujocoCMD(CMDParams.paper(), n_rollers=8)
    r = _renderer_or_skip(sim.model)
    img = sim.render_frame(r)
    r.close()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 1


def test_cli_degrades_with_a_clear_message_without_gl(tmp_path):
    """MUJOCO_GL=osmesa with no libOSMesa: exit code 2 and an install hint, not a traceback."""
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    code = ("import sys; from cmd_env.mujoco.render import main; "
            f"sys.exit(main(['--seconds', '0.1', '--out', r'{tmp_path / 'x.mp4'}']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    if r.returncode == 0:
        pytest.skip("osmesa is installed here, so the no-GL path cannot be exercised")
    assert r.returncode == 2, r.stderr
    assert "libosmesa6" in r.stderr and "Traceback" not in r.stderr


def test_physics_works_when_the_gl_backend_is_broken():
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    code = ("import numpy as np; from cmd_env.model.params import CMDParams; "
            "from cmd_env.mujoco import MujocoCMD; s = MujocoCMD(CMDParams.paper(), n_rollers=8); "
            "s.step(np.zeros(4), 10); print(s.get_state()[0][3])")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert abs(float(r.stdout.strip().splitlines()[-1])) < 1e-3
