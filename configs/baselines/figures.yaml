# Paper-figure scenarios (analytic model, `paper` preset, initial state at rest at the origin).
# Gains: the controller YAMLs above, overridden by `gains:` here (values from the captions).
fig5:
  controller: body_velocity
  reference: [1.0, 1.0, 4.0]          # (v_xr, v_yr, phi_dot_r)
  gains: {theta_bar_p: 0.6, w_bar_1: 2.0, w_bar_2: 4.0}
  t_end: 30.0
fig6:   # experiment, simulated: caption reference (1, 0, 2) (the text says (0, 1, 2))
  controller: body_velocity
  reference: [1.0, 0.0, 2.0]
  gains: {theta_bar_p: 0.4, w_bar_1: 3.0, w_bar_2: 15.0}
  t_end: 10.0
fig7:
  controller: inertial_velocity
  reference: [1.0, 1.0, 6.0]          # (x_dot_r, y_dot_r, phi_dot_r)
  gains: {theta_bar_p: 0.4, v_bar_xf: 2.0, w_bar_2: 4.0}
  t_end: 60.0                         # phi_dot converges slowly (w_bar_2 = 4: tau ~ 6 s)
  rms_window: [40.0, 60.0]            # steady-state limit cycle window of the RMS error [s]
fig8:   # experiment, simulated
  controller: inertial_velocity
  reference: [0.0, 1.0, 3.0]
  gains: {theta_bar_p: 0.4, v_bar_xf: 2.0, w_bar_2: 15.0}
  t_end: 10.0
  rms_window: [5.0, 10.0]
fig11:
  controller: position
  reference: [2.0, 2.0, 6.283185307179586]   # (x_r, y_r, phi_r)
  gains: {v_bar: 1.0}
  velocity_gains: {theta_bar_p: 0.6, v_bar_xf: 3.0, w_bar_2: 15.0}
  t_end: 15.0
fig12:  # experiment, simulated: the text says "exactly the same reference trajectories with
        # identical control gains" as Fig 11 (followed here); the caption gives reference
        # (0, 2, 4 pi) and theta_bar = 0.4 (v_bar_xf 3, w_bar_2 15, phidot_bar 6)
  controller: position
  reference: [2.0, 2.0, 6.283185307179586]
  gains: {v_bar: 1.0}
  velocity_gains: {theta_bar_p: 0.6, v_bar_xf: 3.0, w_bar_2: 15.0}
  t_end: 15.0
