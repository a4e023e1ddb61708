# Backstepping position controller (paper eqs 99-103), cascaded on the inertial-velocity
# controller (its gains: configs/baselines/inertial_velocity.yaml). Source: the author's gains.
gains:
  K_vr: 80.0           # velocity-reference damping (100, 101)
  K_p: 100.0           # position weight
  K_phidot_r: 200.0    # yaw-rate-reference damping (102)
  K_phi: 1.0           # heading weight
  v_bar: 1.0           # |(x_dot_r, y_dot_r)| bound [m/s]
  phidot_bar: 6.0      # |phi_dot_r| bound [rad/s]
  K_slow_r: 20.0       # slow-down exp(-K |x_dot_r - x_dot|) (103) [s/m]
