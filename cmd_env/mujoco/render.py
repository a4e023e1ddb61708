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
from cmd_env.cli import ArgumentParser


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


#: ``cmd-bench render`` bounds: simulated seconds, frame rate, image size (the upper image size is
#: the model's offscreen framebuffer, ``model.vis.global_.offwidth`` x ``offheight``)
SECONDS_RANGE = (0.1, 120.0)
FPS_RANGE = (1, 240)
SIZE_MIN = 16


def _number(kind, lo=None, hi=None):
    """An argparse type: ``kind`` (int or float), finite, within ``[lo, hi]``."""

    def parse(text: str):
        try:
            val = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not (np.isfinite(val) and (lo is None or val >= lo) and (hi is None or val <= hi)):
            lo_s = "" if lo is None else f"{lo:g} <= "
            hi_s = "" if hi is None else f" <= {hi:g}"
            raise argparse.ArgumentTypeError(f"{text!r}: allowed {lo_s}value{hi_s}")
        return val

    return parse


def main(argv: list[str] | None = None) -> int:
    """``cmd-bench render``: MP4 of a MuJoCo rollout under results/videos/.

    Arguments are checked before MuJoCo starts (one line and exit code 2 for a bad one):
    ``0.1 <= --seconds <= 120``, ``1 <= --fps <= 240``, ``16 <= --width/--height <=`` the model's
    offscreen framebuffer (640 x 480 unless the model sets more), ``|--tilt| <= 0.49`` rad. The
    rollout prints progress lines on stderr (it runs at a few x real time), and ``wrote ...``
    only after the video file exists and is not empty.
    """
    from cmd_env import results_dir
    from cmd_env.cli import Progress

    ap = ArgumentParser(prog="cmd-bench render", description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper", help="parameter preset (paper, prototype)")
    ap.add_argument("--scenario", default="circle", choices=SCENARIOS)
    ap.add_argument("--rollers", type=_number(int, 3, 64), default=12, help="rollers per wheel (3-64)")
    ap.add_argument("--seconds", type=_number(float, *SECONDS_RANGE), default=6.0,
                    help=f"simulated seconds, {SECONDS_RANGE[0]:g}-{SECONDS_RANGE[1]:g}")
    ap.add_argument("--tilt", type=_number(float, -0.49, 0.49), default=0.05,
                    help="initial theta_p [rad], |tilt| <= 0.49")
    ap.add_argument("--fps", type=_number(int, *FPS_RANGE), default=30,
                    help=f"frames per second, {FPS_RANGE[0]}-{FPS_RANGE[1]}")
    ap.add_argument("--width", type=_number(int, SIZE_MIN), default=640, help="pixels")
    ap.add_argument("--height", type=_number(int, SIZE_MIN), default=480, help="pixels")
    ap.add_argument("--out", default=None, help="output MP4 (default results/videos/<...>.mp4)")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else (
        results_dir() / "videos" / f"mujoco_{args.preset}_{args.scenario}_{args.rollers}r.mp4")
    if out.suffix.lower() != ".mp4" or out.is_dir():
        ap.error(f"--out {args.out}: allowed a file path ending in .mp4")

    from cmd_env.model.params import CMDParams
    from cmd_env.mujoco.sim import MujocoCMD

    params = CMDParams.preset(args.preset)
    print(f"render: building the MuJoCo model ({args.rollers} rollers per wheel) ...",
          file=sys.stderr, flush=True)
    sim = MujocoCMD(params, n_rollers=args.rollers)
    vis = sim.model.vis.global_
    if args.width > vis.offwidth or args.height > vis.offheight:
        ap.error(f"--width {args.width} --height {args.height}: allowed at most the model's "
                 f"offscreen framebuffer {vis.offwidth} x {vis.offheight}")
    sim.set_state(np.array([0, 0, 0, args.tilt]), np.zeros(4))
    controller = scenario_controller(args.scenario, params)
    prog = Progress(f"render {out.name}", args.seconds, unit="s simulated", every=3.0)

    def with_progress(t, p, v):
        prog.update(t)
        return controller(t, p, v)

    try:
        render_rollout(sim, with_progress, args.seconds, out,
                       fps=args.fps, width=args.width, height=args.height)
    except RenderUnavailableError as exc:
        print(f"cmd-bench render: {exc}", file=sys.stderr)
        return 2
    prog.close()
    if not (out.is_file() and out.stat().st_size > 0):
        print(f"cmd-bench render: error: no video was written to {out}", file=sys.stderr)
        return 1
    xml = out.with_suffix(".xml")
    xml.write_text(sim.to_xml())
    print(f"wrote {out} and {xml}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
