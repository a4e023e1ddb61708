# Robustness curves: one base scenario per task swept over model mismatch (the plant's masses,
# CoM height, pitch inertia, roller friction differ from the controller's nominal `paper` model),
# sensor noise, actuation delay and the torque limit. A scenario "<base>@<sweep>=<value>" per
# point; the leaderboard draws each metric against the sweep value. The `delay` values are
# milliseconds (the env's robustness.action_delay is in seconds and rounds to whole control
# periods: 0-4 periods for the 1 ms baselines, 0 for 0-4 ms at a 10 ms period).
name: robustness
version: 2              # 2: delay values in ms (action_delay in seconds), were control periods
grid_dt: 0.01
tasks:
  BodyVelocity:
    duration: 10.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: step
        reference: [[0.0, 0.3, 0.3, 1.0], [5.0, -0.3, 0.0, -1.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
    sweeps:
      - {name: m_p_scale, values: [0.7, 0.85, 1.0, 1.15, 1.3], env: {params: {m_p: "{paper.m_p * value}"}}}
      - {name: h_scale, values: [0.7, 0.85, 1.0, 1.15, 1.3], env: {params: {h: "{paper.h * value}"}}}
      - {name: I_p_scale, values: [0.7, 1.0, 1.3],
         env: {params: {I_p: ["{paper.I_p[0] * value}", "{paper.I_p[1] * value}", "{paper.I_p[2] * value}"]}}}
      - {name: k_vr_scale, values: [0.25, 0.5, 1.0, 2.0, 4.0], env: {params: {k_vr: "{paper.k_vr * value}"}}}
      - {name: pitch_noise, values: [0.0, 0.005, 0.01, 0.02],
         env: {robustness: {sensor_noise: {theta_p: "{value}", theta_p_dot: "{10 * value}"}}}}
      - {name: delay, values: [0, 1, 2, 4], env: {robustness: {action_delay: "{value / 1000}"}}}
      - {name: tau_limit, values: [0.3, 0.5, 0.75, 1.0], env: {constraints: {tau_limit: "{value}"}}}
  Balance:
    duration: 10.0
    tracking_scale: [0.1, 0.1, 0.2, 0.05]
    scenarios:
      - id: push
        init: {p: [0, 0, 0, 0.05], v: [0, 0, 0, 0]}
        seed: 11
    sweeps:
      - {name: m_p_scale, values: [0.7, 0.85, 1.0, 1.15, 1.3], env: {params: {m_p: "{paper.m_p * value}"}}}
      - {name: h_scale, values: [0.7, 0.85, 1.0, 1.15, 1.3], env: {params: {h: "{paper.h * value}"}}}
      - {name: pitch_noise, values: [0.0, 0.005, 0.01, 0.02],
         env: {robustness: {sensor_noise: {theta_p: "{value}", theta_p_dot: "{10 * value}"}}}}
      - {name: delay, values: [0, 1, 2, 4], env: {robustness: {action_delay: "{value / 1000}"}}}
      - {name: tau_limit, values: [0.3, 0.5, 0.75, 1.0], env: {constraints: {tau_limit: "{value}"}}}
