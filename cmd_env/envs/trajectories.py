"""Time-parametrised reference paths that use the CMD's lateral freedom (compiled, per env).

Every path starts at the origin with zero heading, zero velocity and zero acceleration: the
path is written in a warped time ``s(t)`` that ramps smoothly from rest,

    s(t) = t^3 / T^2 - t^4 / (2 T^3)     (t < T),      s(t) = t - T/2   (t >= T)

(``s' = 3 t^2/T^2 - 2 t^3/T^3`` goes 0 -> 1 with ``s''(0) = s''(T) = 0``), so the reference
position, velocity and acceleration are continuous. For a path ``f(s)``

    r(t) = f(s),  r_dot = f'(s) s',  r_ddot = f''(s) s'^2 + f'(s) s''.

Paths (``(x, y, phi)`` in the inertial frame; ``A`` amplitude [m], ``w`` angular frequency
[rad/s], ``W`` spin/turn parameter; the heading ``phi = 0`` means the axle ``b_x`` is along
``e_x``, so motion along ``x`` at ``phi = 0`` is *sideways* motion that a two-wheeled robot
cannot do):

* ``sideways``: ``x = A sin(w s)``, ``y = 0``, ``phi = 0`` -- oscillate along the axle.
* ``circle``: ``x = A sin(w s)``, ``y = A (1 - cos(w s))``, ``phi = 0`` -- a circle at constant
  heading (the body does not turn while its path does).
* ``figure8``: ``x = A sin(w s)``, ``y = (A/2) sin(2 w s)``, ``phi = 0`` -- a lemniscate of
  Gerono at constant heading.
* ``pirouette``: ``x = 0``, ``y = A sin(w s)``, ``phi = W s`` -- translate while spinning at
  ``W`` rad/s.
* ``gap``: ``x = 0``, ``y = A s`` (``A`` is a speed [m/s] here), ``phi = (pi/2) g(s)`` where
  ``g`` is 1 while passing a gap and 0 elsewhere (smooth quintic turns of ``W`` seconds,
  gaps every ``2 pi / w`` seconds): the robot turns its wide axle into the direction of travel
  and passes a gap narrower than its width sideways, then turns back.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_env.model._fast import jit

PATHS = ("sideways", "circle", "figure8", "pirouette", "gap")
PATH_CODES = {name: i for i, name in enumerate(PATHS)}
PATH_CODES_GAP = PATH_CODES["gap"]  # (a plain int, for the compiled code)
_SIDEWAYS, _CIRCLE, _FIGURE8, _PIROUETTE, _GAP = range(5)


@jit
def _warp(t, T):
    """``(s, s', s'')`` of the smooth start at time ``t`` (ramp time ``T``)."""
    if T <= 0:
        return t, 1.0, 0.0
    if t >= T:
        return t - T / 2, 1.0, 0.0
    return (t**3 / T**2 - t**4 / (2 * T**3), 3 * t**2 / T**2 - 2 * t**3 / T**3,
            6 * t / T**2 - 6 * t**2 / T**3)


@jit
def _quintic(u):
    """Smooth step S(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] (clamped) and its two derivatives."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (10 * u**3 - 15 * u**4 + 6 * u**5, 30 * u**2 - 60 * u**3 + 30 * u**4,
            60 * u - 180 * u**2 + 120 * u**3)


@jit
def _path(code, A, w, W, s):
    """``f(s), f'(s), f''(s)`` of one path: three (x, y, phi) triples."""
    sn, cs = math.sin(w * s), math.cos(w * s)
    fx = fy = fp = dx = dy = dp = ax = ay = ap = 0.0
    if code == _SIDEWAYS or code == _CIRCLE or code == _FIGURE8:
        fx = A * sn
        dx = A * w * cs
        ax = -A * w**2 * sn
    if code == _CIRCLE:
        fy = A * (1 - cs)
        dy = A * w * sn
        ay = A * w**2 * cs
    elif code == _FIGURE8:
        s2, c2 = math.sin(2 * w * s), math.cos(2 * w * s)
        fy = 0.5 * A * s2
        dy = A * w * c2
        ay = -2 * A * w**2 * s2
    elif code == _PIROUETTE:
        fy = A * sn
        dy = A * w * cs
        ay = -A * w**2 * sn
        fp = W * s
        dp = W
    elif code == _GAP:
        period = 2 * math.pi / w
        fy = A * s
        dy = A
        # in each period: turn in at 0.2 P, turn out at 0.2 P + turn + hold (hold = 0.3 P)
        tau = s % period
        a = 0.2 * period
        b = a + W + 0.3 * period
        S1, dS1, ddS1 = _quintic((tau - a) / W)
        S2, dS2, ddS2 = _quintic((tau - b) / W)
        fp = 0.5 * math.pi * (S1 - S2)
        dp = 0.5 * math.pi * (dS1 - dS2) / W
        ap = 0.5 * math.pi * (ddS1 - ddS2) / W**2
    return (fx, fy, fp), (dx, dy, dp), (ax, ay, ap)


@jit
def evaluate_into(code, A, w, W, t, ramp, sel, pos, vel, acc):
    """``pos[j], vel[j], acc[j]`` of env ``j`` at time ``t[j]`` for ``j`` in ``sel`` (all envs if
    ``sel`` is empty): ``r = f(s)``, ``r' = f'(s) s'``, ``r'' = f''(s) s'^2 + f'(s) s''``."""
    all_envs = sel.shape[0] == 0
    n = t.shape[0] if all_envs else sel.shape[0]
    for q in range(n):
        j = q if all_envs else sel[q]
        s, sd, sdd = _warp(t[j], ramp)
        f, d1, d2 = _path(code[j], A[j], w[j], W[j], s)
        for i in range(3):
            pos[j, i] = f[i]
            vel[j, i] = d1[i] * sd
            acc[j, i] = d2[i] * (sd * sd) + d1[i] * sdd


def time_warp(t, ramp: float):
    """``(s, s', s'')`` of the smooth start (see module docstring) at times ``t`` (N,)."""
    out = np.array([_warp(float(x), float(ramp)) for x in np.asarray(t, dtype=float)]).reshape(-1, 3)
    return out[:, 0], out[:, 1], out[:, 2]


def evaluate(code, A, w, W, t, ramp: float = 2.0):
    """Reference ``(pos, vel, acc)``, each (N, 3) = (x, y, phi) and derivatives, at times t."""
    t = np.ascontiguousarray(t, dtype=float)
    n = t.shape[0]
    pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    evaluate_into(np.ascontiguousarray(code, dtype=np.int64), np.ascontiguousarray(A, dtype=float),
                  np.ascontiguousarray(w, dtype=float), np.ascontiguousarray(W, dtype=float), t, float(ramp),
                  np.zeros(0, dtype=np.int64), pos, vel, acc)
    return pos, vel, acc
