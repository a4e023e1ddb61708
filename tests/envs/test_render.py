"""Rendering: rgb_array frames through the MuJoCo visual model on both backends, headless, and
Gymnasium's RecordVideo wrapper records an episode of any task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cmd_env.envs  # noqa: F401


@pytest.mark.parametrize("env_id", ["cmd_env/Trajectory-v0", "cmd_env/Balance-MuJoCo-v0"])
def test_rgb_array_frames(env_id):
    env = gym.make(env_id, render_mode="rgb_array", render_width=160, render_height=120)
    env.reset(seed=0)
    f0 = env.render()
    assert f0.shape == (120, 160, 3) and f0.dtype == np.uint8
    for _ in range(40):
        env.step(env.action_space.sample())
    f1 = env.render()
    assert f1.std() > 5  # an actual scene
    assert not np.array_equal(f0, f1)  # the drawn pose follows the state
    env.close()


def test_analytic_and_mujoco_draw_the_same_pose_alike():
    frames = []
    for be in ("analytic", "mujoco"):
        env = gym.make("cmd_env/Balance-v0", backend=be, render_mode="rgb_array", render_width=160, render_height=120)
        env.reset(seed=3)
        frames.append(env.render().astype(float))
        env.close()
    # same state -> same visual model -> (nearly) the same image
    assert np.mean(np.abs(frames[0] - frames[1])) < 2.0


def test_record_video_wrapper(tmp_path):
    import moviepy  # noqa: F401  (a dependency: RecordVideo writes with it)
    env = gym.make("cmd_env/Position-v0", render_mode="rgb_array", render_width=96, render_height=64,
                   max_episode_steps=20)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    assert list((tmp_path / "videos").glob("*.mp4"))


def test_render_without_mode_warns_and_returns_none():
    env = gym.make("cmd_env/Balance-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_frames_encode_to_mp4_with_imageio(tmp_path):
    """The same frames RecordVideo would collect, written with imageio-ffmpeg (installed)."""
    import imageio.v2 as imageio

    env = gym.make("cmd_env/Trajectory-v0", render_mode="rgb_array", render_width=96, render_height=64)
    env.reset(seed=0)
    path = tmp_path / "trajectory.mp4"
    with imageio.get_writer(path, fps=env.metadata["render_fps"], macro_block_size=16) as w:
        for _ in range(10):
            env.step(env.action_space.sample())
            w.append_data(env.render())
    env.close()
    assert path.stat().st_size > 1000
    frames = imageio.mimread(path)
    assert len(frames) == 10 and frames[0].shape[:2] == (64, 96)
