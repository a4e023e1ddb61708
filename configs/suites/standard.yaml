# The standard suite: the paper's figure references, seeded random references, initial tilts and
# pushes, per task. Every entry is scored on these scenarios (cmd-bench eval --suite standard).
# Durations in seconds; references are rows [t_start, r_0, r_1, r_2] (SI); the env seed drives
# pushes and sensor noise where a scenario enables them. Changing this file changes its hash,
# which every result records: bump `version` when scenarios change.
name: standard
version: 1
grid_dt: 0.01
tasks:
  BodyVelocity:
    duration: 10.0
    tracking_scale: [0.5, 0.5, 2.0]        # m/s, m/s, rad/s (the env's default reference ranges)
    scenarios:
      - id: fig5                           # paper Fig 5: (1, 1, 4), theta_bar 0.6, w_bar (2, 4)
        reference: [[0.0, 1.0, 1.0, 4.0]]
        duration: 30.0
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
      - id: tilt-0.1
        reference: [[0.0, 0.0, 0.0, 0.0]]
        init: {p: [0, 0, 0, 0.1], v: [0, 0, 0, 0]}
      - id: push
        reference: [[0.0, 0.0, 0.5, 0.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
        seed: 7
        env: {robustness: {push: {enabled: true}}}
    random:
      - prefix: rand
        count: 6
        seed: 1000
        segments: 4
        segment_duration: [2.0, 4.0]
        ref_max: [0.5, 0.5, 2.0]
        init_theta_p: 0.05
  InertialVelocity:
    duration: 10.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: fig7                           # paper Fig 7: (1, 1, 6), theta_bar 0.4, v_bar_xf 2, w_bar_2 4
        reference: [[0.0, 1.0, 1.0, 6.0]]
        duration: 60.0
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
        env: {constraints: {theta_bar_p: 0.4, w_bar_1: 2.0, w_bar_2: 4.0}}
      - id: straight
        reference: [[0.0, 0.5, 0.0, 0.0], [4.0, 0.0, 0.5, 0.0], [8.0, 0.0, 0.0, 0.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
    random:
      - prefix: rand
        count: 6
        seed: 2000
        segments: 4
        segment_duration: [2.0, 4.0]
        ref_max: [0.5, 0.5, 2.0]
        init_theta_p: 0.05
  Position:
    duration: 15.0
    tracking_scale: [0.5, 0.5, 1.0]        # m, m, rad
    scenarios:
      - id: fig11                          # paper Fig 11: (2, 2, 2 pi)
        reference: [[0.0, 2.0, 2.0, 6.283185307179586]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
      - id: waypoints
        reference: [[0.0, 1.0, 0.0, 0.0], [5.0, 1.0, 1.0, 1.5708], [10.0, 0.0, 0.0, 0.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
    random:
      - prefix: rand
        count: 6
        seed: 3000
        segments: 2
        segment_duration: [6.0, 8.0]
        ref_max: [1.5, 1.5, 3.14159]
        init_theta_p: 0.05
  Balance:
    duration: 10.0
    tracking_scale: [0.1, 0.1, 0.2, 0.05]  # m, m, rad, rad
    scenarios:
      - id: tilt+0.1
        init: {p: [0, 0, 0, 0.1], v: [0, 0, 0, 0]}
      - id: tilt-0.2
        init: {p: [0, 0, 0, -0.2], v: [0, 0, 0, 0]}
      - id: push-a
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
        seed: 11
        env: {robustness: {push: {enabled: true}}}
      - id: push-b
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
        seed: 12
        env: {robustness: {push: {enabled: true}}}
