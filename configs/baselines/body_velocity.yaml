# Backstepping body-velocity controller (paper eqs 76, 81-87). SI units, angles in rad.
# Source: the author's published gains (author's public code), see docs/baselines.md.
# Sign: K_r here is the author's K_r = -60 with the sign flipped (ours stabilises for K_r > 0;
# the printed eq (82) stabilises for K_r < 0).
gains:
  K_thp: 1000.0        # inner loop (76) [1/s^2] (40 and 80 also used by the author for K_thdp)
  K_thdp: 60.0         # inner loop (76) [1/s]
  K_v: 4.0             # velocity weight
  K_phidot: 0.1        # yaw-rate weight
  K_r: 60.0            # theta_pr damping (author: -60)
  K_w1: 5.0            # w_1 damping
  K_w2: 150.0          # w_2 damping
  theta_bar_p: 0.4     # lean bound [rad]
  w_bar_1: 3.0         # |v_x_dot| bound [m/s^2]
  w_bar_2: 15.0        # |phi_ddot| bound [rad/s^2]
  K_slow: 20.0         # slow-down exp(-K |theta_p - theta_pr|) (87) [1/rad]
  theta_ss_frac: 0.95  # f^-1_vy,ss bounded to this fraction of theta_bar_p (not in the paper)
  dt: 0.001            # control period [s]
  tau_bar: null        # null: tau = Lambda^+ u; a number [N m]: QP of eq (29)
