"""Rendering of a CMD pose through a MuJoCo visual model (headless by default, EGL).

The analytic backend has no MuJoCo model of its own: its state ``(p, v)`` is drawn through a
visual-only MJCF built from the same :class:`~cmd_env.model.CMDParams` (body, wheels, floor;
no dynamics, no contacts are simulated -- only ``mj_kinematics`` runs). When the MuJoCo
backend's own renderer is available (``cmd_env.mujoco``), that one is used instead.

Headless: if neither ``MUJOCO_GL`` nor a display is set, ``MUJOCO_GL=egl`` is chosen before
MuJoCo is imported.
"""

from __future__ import annotations

import math
import os

import numpy as np

from cmd_env.errors import MissingDependencyError


def ensure_headless_gl():
    """Set ``MUJOCO_GL=egl`` (and ``PYOPENGL_PLATFORM``) unless MUJOCO_GL or a display is set."""
    if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


_ensure_gl = ensure_headless_gl


def visual_mjcf(params) -> str:
    """A visual-only MJCF of the robot (root free joint + pitch hinge), from ``params``."""
    r_w = params.r_w
    h = params.h
    half_w = max(abs(x) for x in params.l) + 0.02
    body_h = 2.2 * h
    wheels = []
    for i, (li, ai) in enumerate(zip(params.l, params.alpha)):
        col = "0.15 0.15 0.15 1"
        wheels.append(
            f'<geom name="wheel{i}" type="cylinder" size="{r_w:.4f} 0.012" pos="{li:.4f} 0 0" '
            f'euler="0 90 0" rgba="{col}" contype="0" conaffinity="0"/>'
            f'<geom name="roller{i}" type="capsule" size="0.004 {r_w * 0.5:.4f}" pos="{li:.4f} 0 {-r_w * 0.9:.4f}" '
            f'euler="0 0 {math.degrees(ai):.2f}" rgba="0.9 0.6 0.1 1" contype="0" conaffinity="0"/>'
        )
    return f"""
<mujoco model="cmd_visual">
  <visual><global offwidth="1920" offheight="1080"/><quality shadowsize="2048"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".85 .85 .85" rgb2=".7 .7 .7" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" material="grid" contype="0" conaffinity="0"/>
    <body name="axle" pos="0 0 {r_w:.4f}">
      <freejoint name="root"/>
      {''.join(wheels)}
      <geom name="axle" type="cylinder" size="0.006 {half_w:.4f}" euler="0 90 0" rgba=".5 .5 .5 1" contype="0" conaffinity="0"/>
      <body name="pendulum">
        <joint name="pitch" type="hinge" axis="1 0 0"/>
        <geom name="body" type="box" size="{half_w * 0.9:.4f} 0.025 {body_h / 2:.4f}" pos="0 0 {body_h / 2:.4f}" rgba="0.2 0.45 0.8 1" contype="0" conaffinity="0"/>
        <geom name="head" type="sphere" size="0.018" pos="0 0.03 {body_h:.4f}" rgba="0.9 0.2 0.2 1" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


RENDER_QUALITIES = ("fast", "full")


def set_render_quality(model, quality: str) -> None:
    """``"fast"``: no shadows, no multisampling, no reflections (software GL renders a 480x360
    frame in ~17 ms instead of ~260 ms); ``"full"``: the model's own visual settings. Visual
    options only: the physics is untouched."""
    if quality == "fast":
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
        model.mat_reflectance[:] = 0


class PoseRenderer:
    """Draws ``(p, v)`` of one CMD through the MuJoCo visual model; frames (H, W, 3) uint8.

    Uses the robot model of :mod:`cmd_env.mujoco` (rollers and all; ``set_analytic_pose`` then
    the model's "side" camera) when it imports, else :class:`SimplePoseRenderer`.
    """

    def __init__(self, params, width: int, height: int, quality: str = "fast"):
        self._impl = None
        ensure_headless_gl()
        try:
            import mujoco

            from cmd_env.mujoco.bridge import state_to_qpos_qvel
            from cmd_env.mujoco.render import make_renderer
            from cmd_env.mujoco.sim import MujocoCMD
        except ImportError:
            self._impl = SimplePoseRenderer(params, width, height)
            return
        self._mj = mujoco
        self._to_q = state_to_qpos_qvel
        # the renderer only draws poses: MujocoCMD accepts Rayleigh friction only
        self.sim = MujocoCMD(params.replace(friction="rayleigh"))
        set_render_quality(self.sim.model, quality)
        self.renderer = make_renderer(self.sim.model, int(width), int(height))

    def render(self, p, v, params=None) -> np.ndarray:
        if self._impl is not None:
            return self._impl.render(p, v, params)
        # what cmd_env.mujoco.bridge.set_analytic_pose does, with the roller geometries cached
        sim = self.sim
        self._to_q(sim.built, sim.data.qpos, sim.data.qvel, np.asarray(p, float), np.asarray(v, float),
                   sim.geometries)
        self._mj.mj_forward(sim.model, sim.data)
        return np.array(sim.render_frame(self.renderer), dtype=np.uint8, copy=True)

    def close(self):
        if self._impl is not None:
            self._impl.close()
        elif self.renderer is not None:
            self.renderer.close()
            self.renderer = None


class SimplePoseRenderer:
    """Fallback: a visual-only MJCF (body, wheels, floor) when ``cmd_env.mujoco`` is absent."""

    def __init__(self, params, width: int, height: int):
        _ensure_gl()
        try:
            import mujoco
        except ImportError as e:  # pragma: no cover
            raise MissingDependencyError("mujoco", purpose="rendering") from e
        self._mj = mujoco
        self.params = params
        self.model = mujoco.MjModel.from_xml_string(visual_mjcf(params))
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, height=int(height), width=int(width))
        self.cam = mujoco.MjvCamera()
        self.cam.distance = 1.0
        self.cam.elevation = -25.0
        self.cam.azimuth = 135.0

    def render(self, p, v, params=None) -> np.ndarray:
        mj = self._mj
        x, y, phi, th = (float(a) for a in p)
        q = self.data.qpos
        q[0], q[1], q[2] = x, y, self.params.r_w
        q[3], q[4], q[5], q[6] = math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)
        q[7] = th
        mj.mj_kinematics(self.model, self.data)
        self.cam.lookat[:] = (x, y, self.params.r_w + self.params.h)
        self.renderer.update_scene(self.data, self.cam)
        return self.renderer.render().copy()

    def close(self):
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
