"""Reward and termination kernels that tasks declare (``Task.reward_kernel``, ``Task.termination_kernel``).

A task owns its reward and its termination: its module names the two compiled kernels, and the
fused step of the task (:mod:`cmd_env.envs._fused`) is generated from them. The kernels here are
the ones the built-in tasks declare; a task may write its own with the same signatures:

* ``reward_kernel(s, w, rec, R, j) -> float``: the reward of env ``j``, after the observation;
  it writes the five terms ``rec.reward_terms[j, :]`` (alive, tracking, effort, constraint,
  fall: ``info["reward_terms"]``) and returns their sum;
* ``termination_kernel(s, w, R, j) -> bool``: whether env ``j`` failed the task this step (a
  fall; ``info["fell"]``), from the true state after the step. Numerical divergence always
  terminates as well (``info["diverged"]``; the core's, not the task's).

``s``, ``w``, ``rec`` are the core's named settings, state and step record
(:mod:`cmd_env.envs._layout`): ``w.err[j]`` the task's tracking error (true state, SI),
``w.tau_act[j]`` the applied torques, ``rec.cpen[j]`` the mean clipped constraint excess,
``rec.terminated[j]`` the termination, ``w.S[0, j]`` / ``w.S[1, j]`` the true ``p`` / ``v``;
``s.w_alive`` .. ``s.w_fall`` and ``w.track_scale`` the ``reward`` configuration; ``R`` the
task's reference data.
"""

from __future__ import annotations

import math

from cmd_env.model._fast import jit


@jit(inline=True)
def tracking_reward(s, w, rec, R, j):
    """``w_alive + w_track g(e) - w_effort mean_i (tau_i / tau_max)^2 - w_constraint cpen
    - w_fall [terminated]`` with the tracking term ``g = exp(-sum_i (e_i / s_i)^2)``
    (``track_form`` "gauss") or ``g = 1 / (1 + sum_i |e_i / s_i|)`` ("l1"), both in [0, 1]
    (``s_i`` = 1 without ``track_scale``; a NaN tracking term counts 0). With ``w_alive >=
    w_effort + w_constraint`` every step before termination earns ``r >= 0``: a fall is never
    better than staying up."""
    acc = 0.0
    for i in range(w.err.shape[1]):
        e = w.err[j, i]
        if s.has_ts:
            e = e / w.track_scale[i]
        acc += abs(e) if s.track_form == 1 else e * e
    track = 1.0 / (1.0 + acc) if s.track_form == 1 else math.exp(-acc)
    if track != track:
        track = 0.0
    nw = s.nw
    eff = 0.0
    for i in range(nw):
        a = w.tau_act[j, i]
        a = a / s.tau_max
        eff += a * a
    eff = eff / nw
    t_alive = s.w_alive
    t_track = s.w_track * track
    t_eff = -s.w_effort * eff
    t_con = -s.w_constraint * rec.cpen[j]
    t_fall = -s.w_fall if rec.terminated[j] else 0.0
    terms = rec.reward_terms
    terms[j, 0] = t_alive
    terms[j, 1] = t_track
    terms[j, 2] = t_eff
    terms[j, 3] = t_con
    terms[j, 4] = t_fall
    return t_alive + t_track + t_eff + t_con + t_fall


@jit(inline=True)
def fall_or_roll_over(s, w, R, j):
    """``|theta_p| > fall_threshold`` or (MuJoCo) rolled over about ``b_y``."""
    return abs(w.S[0, j, 3]) > s.fall_threshold or w.tipped[j] != 0
