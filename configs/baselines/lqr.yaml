# LQR on the upright linearisation, states (theta_p, v_x, v_y, phi_dot, theta_p_dot), input u.
# Not from the paper: a simple reference point (weights chosen here, see docs/baselines.md).
gains:
  q_theta: 100.0       # [1/rad^2]
  q_vx: 10.0           # [s^2/m^2]
  q_vy: 10.0
  q_phidot: 1.0        # [s^2/rad^2]
  q_thetadot: 1.0
  r_u1: 1.0            # [1/N^2]
  r_u2: 1.0
  r_u3: 100.0          # [1/(N m)^2]
  theta_ref_bound: 0.6 # feed-forward lean bound [rad]
  dt: 0.001
  tau_bar: null
