# Backstepping inertial-velocity controller (paper eqs 76, 94-98). SI units.
# Source: the author's published gains; K_r = -(author's -150), see docs/baselines.md.
gains:
  K_thp: 1000.0
  K_thdp: 60.0
  K_v: 6.0
  K_phidot: 0.1
  K_r: 150.0           # author: -150
  K_w1: 50.0
  K_w2: 150.0
  theta_bar_p: 0.4     # [rad]
  v_bar_xf: 2.0        # |w_1 - phi_dot v_y| bound [m/s^2] (eq 94)
  w_bar_2: 15.0        # [rad/s^2]
  K_slow: 20.0         # (87) on the 2nd and 3rd terms of (96)
  theta_ss_frac: 0.95
  dt: 0.001
  tau_bar: null
