# A tiny suite for tests and the demo: two short scenarios per task.
name: smoke
version: 1
grid_dt: 0.01
tasks:
  BodyVelocity:
    duration: 2.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: step
        reference: [[0.0, 0.3, 0.2, 1.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
  InertialVelocity:
    duration: 2.0
    tracking_scale: [0.5, 0.5, 2.0]
    scenarios:
      - id: step
        reference: [[0.0, 0.3, 0.2, 1.0]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
  Position:
    duration: 2.0
    tracking_scale: [0.5, 0.5, 1.0]
    scenarios:
      - id: step
        reference: [[0.0, 0.3, 0.2, 0.5]]
        init: {p: [0, 0, 0, 0], v: [0, 0, 0, 0]}
  Balance:
    duration: 2.0
    tracking_scale: [0.1, 0.1, 0.2, 0.05]
    scenarios:
      - id: tilt
        init: {p: [0, 0, 0, 0.05], v: [0, 0, 0, 0]}
