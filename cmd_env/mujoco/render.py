"""Offscreen rendering of MuJoCo CMD rollouts to MP4 (``cmd-bench render``).

The GL backend comes from ``MUJOCO_GL`` (``egl`` by default here; ``osmesa`` needs Debian's
``libosmesa6``). If no backend can make a context, :class:`RenderUnavailableError` says what to
install instead of a crash deep inside OpenGL. The camera follows the robot (``trackcom``) and
the path of B is drawn as a trace of small markers.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from cmd_env.errors import CMDError


class RenderUnavailableError(CMDError, RuntimeError):
    """No OpenGL backend could create an offscreen context."""


def _ensure_gl_env() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def make_renderer(model, width: int = 640, height: int = 480):
    """A ``mujoco.Renderer``, or :class:`RenderUnavailableError` with the fix."""
    _ensure_gl_env()
    import mujoco

    from cmd_env import mujoco as _pkg

    if _pkg.GL_IMPORT_ERROR is not None:
        raise RenderUnavailableError(
            f"no offscreen GL: {_pkg.GL_IMPORT_ERROR}. Use MUJOCO_GL=egl with an EGL driver "
            "(libegl1), or MUJOCO_GL=osmesa after `apt-get install libosmesa6`."
        )
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - GL failures come as many exception types
        backend = os.environ.get("MUJOCO_GL")
        raise RenderUnavailableError(
            f"offscreen rendering with MUJOCO_GL={backend} failed ({type(exc).__name__}: {exc}). "
            "MUJOCO_GL must be set before mujoco is first imported. "
            "Use MUJOCO_GL=egl with a GPU/EGL driver (libegl1), or MUJOCO_GL=osmesa with "
            "`apt-get install libosmesa6`."
        ) from exc


def _add_trace(scene, points, rgba=(0.1, 0.7, 0.2, 1.0), radius=0.006) -> None:
    import mujoco

    for pnt in points:
        if scene.ngeom >= scene.maxgeom:
            break
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
            np.array([pnt[0], pnt[1], 0.002]), np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32),
        )
        scene.ngeom += 1


def render_rollout(sim, controller, t_end: float, path: str | Path, fps: int = 30,
                   width: int = 640, height: int = 480, dt_ctrl: float = 0.002,
                   camera: str = "side", max_trace: int = 400) -> Path:
    """Run ``controller(t, p, v) -> tau`` on ``sim`` and write an MP4 to ``path``."""
    import imageio.v2 as imageio

    renderer = make_renderer(sim.model, width, height)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sub = max(1, int(round(dt_ctrl / sim.dt)))
    n = int(round(t_end / dt_ctrl))
    frame_every = max(1, int(round(1.0 / (fps * dt_ctrl))))
    trace: list[np.ndarray] = []
    t0 = sim.time
    with imageio.get_writer(path, "ffmpeg", fps=fps, codec="libx264", macro_block_size=8) as writer:
        for k in range(n):
            p, v = sim.get_state()
            sim.step(controller(sim.time - t0, p, v), n_substeps=sub)
            if k % frame_every == 0:
                trace.append(sim.sensors.base_pose()[:2].copy())
                renderer.update_scene(sim.data, camera=camera)
                _add_trace(renderer.scene, trace[-max_trace:])
                writer.append_data(renderer.render())
    renderer.close()
    return path


SCENARIOS = ("balance", "strafe", "turn", "circle")


def scenario_controller(name: str, params):
    """A velocity-tracking LQR (with model feedforward) for a named demo scenario."""
    from cmd_env.mujoco.checks import REDUCED, LQRController, lean_for, steady_input

    targets = {"balance": (0.0, 0.0, 0.0), "strafe": (0.3, 0.0, 0.0), "turn": (0.0, 0.0, 1.5),
               "circle": (0.0, 0.4, 1.0)}
    if name not in targets:
        from cmd_env.errors import ParameterError

        raise ParameterError("scenario", name, f"one of {SCENARIOS}")
    vx, vy, pd = targets[name]
    th = lean_for(0.0, vx, vy, pd, params)
    u = steady_input(th, vx, vy, pd, params)

    def ref(t):
        s = min(1.0, t / 1.0)
        xr = np.zeros(8)
        xr[3], xr[4], xr[5], xr[6] = s * th, s * vx, s * vy, s * pd
        return xr, s * u

    return LQRController(params, REDUCED, ref, q=np.diag([100.0, 100.0, 10.0, 1.0, 1.0]),
                         r=np.eye(3))


def main(argv: list[str] | None = None) -> int:
    """``cmd-bench render``: MP4 of a MuJoCo rollout under results/videos/."""
    from cmd_env import results_dir

    ap = argparse.ArgumentParser(prog="cmd-bench render", description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper", help="parameter preset (paper, prototype)")
    ap.add_argument("--scenario", default="circle", choices=SCENARIOS)
    ap.add_argument("--rollers", type=int, default=12, help="rollers per wheel")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--tilt", type=float, default=0.05, help="initial theta_p [rad]")
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--out", default=None, help="output MP4 (default results/videos/<...>.mp4)")
    args = ap.parse_args(argv)

    from cmd_env.model.params import CMDParams
    from cmd_env.mujoco.sim import MujocoCMD

    params = CMDParams.preset(args.preset)
    sim = MujocoCMD(params, n_rollers=args.rollers)
    sim.set_state(np.array([0, 0, 0, args.tilt]), np.zeros(4))
    out = Path(args.out) if args.out else (
        results_dir() / "videos" / f"mujoco_{args.preset}_{args.scenario}_{args.rollers}r.mp4")
    try:
        render_rollout(sim, scenario_controller(args.scenario, params), args.seconds, out,
                       fps=args.fps, width=args.width, height=args.height)
    except RenderUnavailableError as exc:
        print(f"cmd-bench render: {exc}", file=sys.stderr)
        return 2
    xml = out.with_suffix(".xml")
    xml.write_text(sim.to_xml())
    print(f"wrote {out} and {xml}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
