# Constrained nonlinear MPC (baselines/mpc.py). Not from the paper: settings chosen here, see
# docs/baselines.md ("Nonlinear MPC"). Bounds = the envs' ConstraintSpec defaults (Fig 5 values);
# an env's spec replaces them (MPCController(..., spec=env.unwrapped.constraint_spec)).
dt: 0.02              # control period = shooting interval [s]
horizon: 25           # shooting intervals N (0.5 s)
substeps: 1           # RK4 steps per interval in the internal model (20 ms; 2 costs 1.6x)
model: nonlinear      # nonlinear (generated model under CasADi) | linear (upright linearisation)
terminal: dare        # terminal cost: dare (DARE solution of the upright linearisation) | none
accel_mode: auto      # v_x_dot bound on: total | forced (v_x_dot - v_y phi_dot, eq 94) | auto (the
                      # envs' defaults: forced on inertial_velocity and position, total otherwise)
theta_p: 0.6          # |theta_p| bound [rad]
v_x_dot: 2.0          # |v_x_dot| bound [m/s^2]
phi_ddot: 4.0         # |phi_ddot| bound [rad/s^2]
tau: null             # per-wheel |tau| bound [N m]; null: params.tau_max (1 N m)
bound_margin: 0.97    # the MPC enforces this fraction of the lean/acceleration bounds
soft: [theta_p, v_x_dot, phi_ddot]   # relaxed by a penalised slack only where infeasible
slack_l1: 10000.0     # exact L1 penalty on the slacks
slack_l2: 100.0       # quadratic penalty on the slacks
solver:
  name: ipopt         # ipopt | sqpmethod (qrqp; max_iter 1 = real-time iteration) | fatrop
  max_iter: 50
  tol: 1.0e-6
  accept_tol: 1.0e-5  # a non-converged iterate is used if it violates the constraints by <= this
  qpsol: qrqp
  options: {}         # passed to casadi.nlpsol (e.g. {ipopt.print_level: 5})
  task_options:       # per task, over `options`: the adaptive barrier update (the default) takes
                      # 50 iterations (the limit) a step on the position task; monotone ~10
    position: {ipopt.mu_strategy: monotone}
weights:              # stage cost dt * (e' Q e + r_tau |tau - tau_t|^2 + r_dtau |dtau|^2)
  body_velocity:   {q_theta: 1.0, q_vx: 10.0, q_vy: 10.0, q_phidot: 1.0, q_thetadot: 0.1, r_tau: 0.1, r_dtau: 0.0}
  inertial_velocity: {q_theta: 0.1, q_vx: 10.0, q_vy: 10.0, q_phidot: 1.0, q_thetadot: 0.1, r_tau: 0.1, r_dtau: 0.0}
  position:        {q_pos: 20.0, q_phi: 2.0, q_theta: 1.0, q_vx: 1.0, q_vy: 1.0, q_phidot: 0.1, q_thetadot: 0.1, r_tau: 0.1, r_dtau: 0.0}
  balance:         {q_pos: 20.0, q_phi: 2.0, q_theta: 1.0, q_vx: 1.0, q_vy: 1.0, q_phidot: 0.1, q_thetadot: 0.1, r_tau: 0.1, r_dtau: 0.0}
