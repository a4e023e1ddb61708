"""Time-parametrised reference paths that use the CMD's lateral freedom (vectorised).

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

import numpy as np

PATHS = ("sideways", "circle", "figure8", "pirouette", "gap")
PATH_CODES = {name: i for i, name in enumerate(PATHS)}


def time_warp(t, ramp: float):
    """``(s, s', s'')`` of the smooth start (see module docstring); ``t`` (N,)."""
    t = np.asarray(t, dtype=float)
    T = float(ramp)
    if T <= 0:
        return t.copy(), np.ones_like(t), np.zeros_like(t)
    tc = np.minimum(t, T)
    s_in = tc**3 / T**2 - tc**4 / (2 * T**3)
    sd_in = 3 * tc**2 / T**2 - 2 * tc**3 / T**3
    sdd_in = 6 * tc / T**2 - 6 * tc**2 / T**3
    after = t >= T
    s = np.where(after, t - T / 2, s_in)
    sd = np.where(after, 1.0, sd_in)
    sdd = np.where(after, 0.0, sdd_in)
    return s, sd, sdd


def _quintic(u):
    """Smooth step S(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] (clamped) and its two derivatives."""
    inside = (u > 0) & (u < 1)
    uc = np.clip(u, 0.0, 1.0)
    S = 10 * uc**3 - 15 * uc**4 + 6 * uc**5
    dS = np.where(inside, 30 * uc**2 - 60 * uc**3 + 30 * uc**4, 0.0)
    ddS = np.where(inside, 60 * uc - 180 * uc**2 + 120 * uc**3, 0.0)
    return S, dS, ddS


def path_functions(code, A, w, W, s):
    """``f(s), f'(s), f''(s)`` for each env, arrays (N, 3); ``code`` (N,) path codes."""
    N = s.shape[0]
    f = np.zeros((N, 3))
    d1 = np.zeros((N, 3))
    d2 = np.zeros((N, 3))
    sn, cs = np.sin(w * s), np.cos(w * s)

    m = code == PATH_CODES["sideways"]
    if m.any():
        f[m, 0] = A[m] * sn[m]
        d1[m, 0] = A[m] * w[m] * cs[m]
        d2[m, 0] = -A[m] * w[m] ** 2 * sn[m]
    m = code == PATH_CODES["circle"]
    if m.any():
        f[m, 0] = A[m] * sn[m]
        f[m, 1] = A[m] * (1 - cs[m])
        d1[m, 0] = A[m] * w[m] * cs[m]
        d1[m, 1] = A[m] * w[m] * sn[m]
        d2[m, 0] = -A[m] * w[m] ** 2 * sn[m]
        d2[m, 1] = A[m] * w[m] ** 2 * cs[m]
    m = code == PATH_CODES["figure8"]
    if m.any():
        s2, c2 = np.sin(2 * w[m] * s[m]), np.cos(2 * w[m] * s[m])
        f[m, 0] = A[m] * sn[m]
        f[m, 1] = 0.5 * A[m] * s2
        d1[m, 0] = A[m] * w[m] * cs[m]
        d1[m, 1] = A[m] * w[m] * c2
        d2[m, 0] = -A[m] * w[m] ** 2 * sn[m]
        d2[m, 1] = -2 * A[m] * w[m] ** 2 * s2
    m = code == PATH_CODES["pirouette"]
    if m.any():
        f[m, 1] = A[m] * sn[m]
        d1[m, 1] = A[m] * w[m] * cs[m]
        d2[m, 1] = -A[m] * w[m] ** 2 * sn[m]
        f[m, 2] = W[m] * s[m]
        d1[m, 2] = W[m]
    m = code == PATH_CODES["gap"]
    if m.any():
        v = A[m]
        period = 2 * np.pi / w[m]
        turn = W[m]
        f[m, 1] = v * s[m]
        d1[m, 1] = v
        # in each period: turn in at 0.2 P, turn out at 0.2 P + turn + hold (hold = 0.3 P)
        tau = np.mod(s[m], period)
        a = 0.2 * period
        b = a + turn + 0.3 * period
        S1, dS1, ddS1 = _quintic((tau - a) / turn)
        S2, dS2, ddS2 = _quintic((tau - b) / turn)
        f[m, 2] = 0.5 * np.pi * (S1 - S2)
        d1[m, 2] = 0.5 * np.pi * (dS1 - dS2) / turn
        d2[m, 2] = 0.5 * np.pi * (ddS1 - ddS2) / turn**2
    return f, d1, d2


def evaluate(code, A, w, W, t, ramp: float = 2.0):
    """Reference ``(pos, vel, acc)``, each (N, 3) = (x, y, phi) and derivatives, at times t."""
    code = np.asarray(code)
    t = np.asarray(t, dtype=float)
    s, sd, sdd = time_warp(t, ramp)
    f, d1, d2 = path_functions(code, np.asarray(A, float), np.asarray(w, float), np.asarray(W, float), s)
    vel = d1 * sd[:, None]
    acc = d2 * (sd**2)[:, None] + d1 * sdd[:, None]
    return f, vel, acc
