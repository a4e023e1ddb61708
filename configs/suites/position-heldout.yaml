# Held-out Position scenarios (not the standard suite's, not used for training or for choosing the
# recipe of any entry): 16 seeded random references (seed 7000) and a 2 pi and a -2 pi turn at
# other positions than Fig 11. A check of Position claims against a suite an entry was not tuned on
# (docs/agents.md, "Position within backstepping's margins"); no leaderboard table is built from it.
name: position-heldout
version: 1
grid_dt: 0.01
tasks:
  Position:
    duration: 15.0
    tracking_scale: [0.5, 0.5, 1.0]
    scenarios:
      - id: turn+2pi
        reference: [[0.0, -1.0, 1.5, 6.283185307179586]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
      - id: turn-2pi
        reference: [[0.0, 1.5, -0.5, -6.283185307179586]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
    random:
      - prefix: val
        count: 16
        seed: 7000
        segments: 2
        segment_duration: [6.0, 8.0]
        ref_max: [1.5, 1.5, 3.14159]
        init_theta_p: 0.05
