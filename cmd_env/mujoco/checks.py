"""Agreement experiments between the MuJoCo roller model and the analytic model.

Used by the tests (tests/mujoco), the settings study and the ripple measurement
(``python -m cmd_env.mujoco.study``). Nothing here retypes dynamics: analytic predictions come
from ``cmd_env.model``.

Conventions of the harness:

* **Held upright**: an external "hand" applies a PD torque about the axle to the pendulum
  (``xfrc_applied``), ``-K_p theta_p - K_d theta_p_dot``, so the kinematics can be checked
  without a balancing controller. Nothing else is constrained: heave, roll, yaw, translation and
  every wheel/roller rotation are free and carried by the contacts.
* **Wheel-rate servo**: each motor runs a PI loop on its *absolute* wheel rate
  (encoder + gyro) towards ``J v_cmd`` (eq 8), with the command ramped up smoothly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_env.analysis import steady_state as _steady_state
from cmd_env.model.dynamics import friction_matrix
from cmd_env.model.kinematics import forward_kinematics, inertial_to_body, inverse_kinematics
from cmd_env.mujoco.sim import MujocoCMD


@dataclass
class KinematicsResult:
    command: np.ndarray  # (v_x, v_y, phi_dot) commanded
    measured: np.ndarray  # mean body velocity over the window
    rel_error: float  # |measured - command|_W / |command|_W, W = diag(1, 1, L)
    component_error: np.ndarray  # per-component |err| / |command|_W (phi_dot scaled by L)
    axle_ripple: float  # peak-to-peak axle height in the window [m]
    yaw_rate_ripple: float  # peak-to-peak phi_dot in the window [rad/s]
    wheel_rates: np.ndarray  # (n_w,) mean absolute wheel rates over the window
    wheel_fk: np.ndarray  # eq (8) inverted (least squares) on the mean measured wheel rates
    fk_error: float  # |measured - wheel_fk|_W / |command|_W: slip, independent of the servo
    servo_error: float  # |mean wheel rates - J v_cmd| / |J v_cmd|
    t: np.ndarray
    vel: np.ndarray  # (T, 3)
    height: np.ndarray  # (T,)


def hold_upright(sim: MujocoCMD, kp: float = 60.0, kd: float = 3.0) -> None:
    """Set the external PD torque about the axle that holds the pendulum upright."""
    th, thd = sim.sensors.pitch(), sim.sensors.pitch_rate()
    axle = sim.data.xmat[sim.index.pendulum_body].reshape(3, 3)[:, 0]
    sim.data.xfrc_applied[sim.index.pendulum_body, 3:6] = (-kp * th - kd * thd) * axle


def length_scale(params) -> float:
    return float(np.max(np.abs(params.l_arr)))


def run_wheel_rates(
    sim: MujocoCMD,
    body_vel_cmd,
    t_ramp: float = 0.4,
    t_settle: float = 0.4,
    t_measure: float = 1.0,
    kp: float = 0.05,
    ki: float = 50.0,
    hold=True,
) -> KinematicsResult:
    """Servo the wheels to eq (8)'s rates for ``body_vel_cmd`` and measure the body velocity."""
    prm = sim.params
    cmd = np.asarray(body_vel_cmd, dtype=float)
    w_final = inverse_kinematics(cmd, prm)
    dt = sim.dt
    n_ramp, n_settle, n_meas = (int(round(t / dt)) for t in (t_ramp, t_settle, t_measure))
    integ = np.zeros(prm.n_w)
    ts, vels, hs, ws = [], [], [], []
    for k in range(n_ramp + n_settle + n_meas):
        s = min(1.0, (k * dt) / t_ramp) if t_ramp > 0 else 1.0
        s = 0.5 - 0.5 * math.cos(math.pi * s)
        w_ref = s * w_final
        w = sim.sensors.wheel_rates_absolute()
        err = w_ref - w
        integ += err * dt
        tau = kp * err + ki * kp * integ
        if hold:
            hold_upright(sim)
        sim.step(np.clip(tau, -prm.tau_max, prm.tau_max))
        if k >= n_ramp + n_settle:
            ts.append(sim.time)
            vels.append(sim.sensors.body_velocity())
            hs.append(sim.sensors.base_height())
            ws.append(sim.sensors.wheel_rates_absolute())
    vel = np.array(vels)
    wmean = np.mean(ws, axis=0)
    wfk = forward_kinematics(wmean, prm)
    meas = vel.mean(axis=0)
    W = np.array([1.0, 1.0, length_scale(prm)])
    nrm = np.linalg.norm(cmd * W)
    err = (meas - cmd) * W
    return KinematicsResult(
        command=cmd, measured=meas, rel_error=float(np.linalg.norm(err) / nrm),
        component_error=np.abs(err) / nrm,
        wheel_rates=wmean, wheel_fk=wfk,
        fk_error=float(np.linalg.norm((meas - wfk) * W) / nrm),
        servo_error=float(np.linalg.norm(wmean - w_final) / np.linalg.norm(w_final)),
        axle_ripple=float(np.ptp(hs)), yaw_rate_ripple=float(np.ptp(vel[:, 2])),
        t=np.array(ts), vel=vel, height=np.array(hs),
    )


KINEMATIC_CASES = {
    "v_x": (0.2, 0.0, 0.0),
    "v_y": (0.0, 0.2, 0.0),
    "phi_dot": (0.0, 0.0, 1.0),
    "mixed_xy": (0.15, 0.15, 0.0),
    "mixed_all": (0.1, -0.15, 0.8),
}


def dominant_frequency(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """(frequency [Hz], amplitude) of the largest non-DC spectral peak of ``x(t)``."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = len(x)
    win = np.hanning(n)
    X = np.fft.rfft(x * win)
    f = np.fft.rfftfreq(n, d=float(np.mean(np.diff(t))))
    k = 1 + int(np.argmax(np.abs(X[1:])))
    amp = 2.0 * np.abs(X[k]) / np.sum(win)
    return float(f[k]), float(amp)


# ============================================================================ dynamics agreement
def f_vy_ss(theta_p, v_x, v_y, phi_dot, params) -> float:
    """Steady-state ``v_y_dot`` (paper, after eq 80): ``w = 0``, ``theta_p_dot = 0``.

    ``cmd_env.analysis.steady_state.f_vy_ss`` (scalar). :func:`f_vy_ss_from_model` is a second
    implementation straight from ``cmd_env.model.drift_and_input`` (the tests compare them).
    """
    return float(_steady_state.f_vy_ss(theta_p, v_x, v_y, phi_dot, params))


def f_vy_ss_from_model(theta_p, v_x, v_y, phi_dot, params) -> float:
    """``f_vy_ss`` straight from ``cmd_env.model.drift_and_input`` (a second implementation)."""
    return _steady(theta_p, v_x, v_y, phi_dot, params)[1]


def _steady(theta_p, v_x, v_y, phi_dot, params):
    from cmd_env.model import drift_and_input

    p = np.array([0.0, 0.0, 0.0, theta_p])
    v = np.array([v_x, v_y, phi_dot, 0.0])
    f, G = drift_and_input(p, v, params)
    rows = [0, 2, 3]
    u = np.linalg.solve(G[rows, :], -f[rows])
    return u, float(f[1] + G[1] @ u)


def steady_input(theta_p, v_x, v_y, phi_dot, params) -> np.ndarray:
    """The ``u`` that holds ``v_x_dot = phi_ddot = theta_p_ddot = 0`` at this state (model)."""
    return _steady(theta_p, v_x, v_y, phi_dot, params)[0]


def lean_for(a_y: float, v_x: float, v_y: float, phi_dot: float, params,
             bound: float = math.pi / 2) -> float:
    """The steady lean ``theta_p`` with ``f_vy_ss(theta_p, ...) = a_y``:
    ``cmd_env.analysis.steady_state.theta_ss`` (raises ``InfeasibleError`` without a root
    within ``|theta_p| <= bound``)."""
    return float(_steady_state.theta_ss(a_y, v_x, v_y, phi_dot, params, bound=bound))


STATE_NAMES = ("x", "y", "phi", "theta_p", "v_x", "v_y", "phi_dot", "theta_p_dot")
REDUCED = (3, 4, 5, 6, 7)  # theta_p, v_x, v_y, phi_dot, theta_p_dot: no position feedback


def lqr_gain(params, states=tuple(range(8)), q=None, r=None) -> np.ndarray:
    """Continuous LQR gain K (3 x len(states)) on ``cmd_env.model.linearize``, input ``u``."""
    from scipy.linalg import solve_continuous_are

    from cmd_env.model import linearize

    A, B = linearize(params)
    s = list(states)
    A, B = A[np.ix_(s, s)], B[s, :]
    qd = {"x": 10.0, "y": 10.0, "phi": 1.0, "theta_p": 100.0, "v_x": 1.0, "v_y": 1.0,
          "phi_dot": 0.1, "theta_p_dot": 1.0}
    Q = np.diag([qd[STATE_NAMES[i]] for i in s]) if q is None else np.asarray(q)
    R = np.diag([1.0, 1.0, 100.0]) if r is None else np.asarray(r)
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


class LQRController:
    """``tau = clip(Lambda^+ (-K (x - x_ref)), +-tau_max)`` on (part of) ``x = [p, v]``.

    ``ref(t)`` returns the 8-vector reference (default zero), or a pair (reference, u_ff) with
    a feedforward input; position errors are rotated into the body frame so that the gain of the
    upright linearisation applies at any heading.
    """

    def __init__(self, params, states=tuple(range(8)), ref=None, **kw):
        self.params = params
        self.states = list(states)
        self.K = lqr_gain(params, states, **kw)
        self.ref = ref

    def __call__(self, t: float, p, v) -> np.ndarray:
        x = np.concatenate([p, v])
        u_ff = np.zeros(3)
        if self.ref is None:
            xr = np.zeros(8)
        else:
            r = self.ref(t)
            if isinstance(r, tuple):
                r, u_ff = r
            xr = np.asarray(r, dtype=float)
        e = x - xr
        e[0], e[1] = inertial_to_body(p[2], e[0], e[1])
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        u = u_ff - self.K @ e[self.states]
        tau = self.params.Lambda_pinv @ u
        return np.clip(tau, -self.params.tau_max, self.params.tau_max)


def closed_loop(backend, controller, p0, v0, t_end: float, dt_ctrl: float = 0.002, params=None):
    """Run ``controller`` at ``1/dt_ctrl`` Hz on ``backend`` (a MujocoCMD, or ``"analytic"``).

    Returns ``(t (T,), P (T, 4), V (T, 4), TAU (T, n_w))`` sampled at the control rate.
    """
    from cmd_env.model import rk4_step

    n = int(round(t_end / dt_ctrl))
    ts, Ps, Vs, Ts = [], [], [], []
    if backend == "analytic":
        p, v = np.array(p0, float), np.array(v0, float)
        for k in range(n):
            tau = controller(k * dt_ctrl, p, v)
            ts.append(k * dt_ctrl), Ps.append(p), Vs.append(v), Ts.append(tau)
            p, v = rk4_step(p, v, tau, params, dt_ctrl, substeps=2)
    else:
        sim = backend
        sub = max(1, int(round(dt_ctrl / sim.dt)))
        sim.set_state(p0, v0)
        t0 = sim.time
        for k in range(n):
            p, v = sim.get_state()
            tau = controller(sim.time - t0, p, v)
            ts.append(sim.time - t0), Ps.append(p), Vs.append(v), Ts.append(tau)
            sim.step(tau, n_substeps=sub)
    return np.array(ts), np.array(Ps), np.array(Vs), np.array(Ts)


@dataclass
class LeanResult:
    case: str
    theta_mujoco: float
    theta_analytic_closed_loop: float  # same controller, analytic backend
    theta_f_vy_ss: float  # f_vy_ss^-1 at the MuJoCo run's measured (a_y, v_x, v_y, phi_dot)
    a_y: float
    v_x: float
    v_y: float
    phi_dot: float
    rel_error: float  # |theta_mujoco - theta_f_vy_ss| / |theta_f_vy_ss|


def steady_lean(sim: MujocoCMD, case: str, a_y=0.0, v_x=0.0, phi_dot=0.0, t_end=4.0,
                t_window=1.5, dt_ctrl=0.002) -> LeanResult:
    """Drive to a constant ``v_y`` acceleration ``a_y`` (ramp reference) or a steady turn at
    ``(v_x, phi_dot)`` with the velocity LQR (no position feedback); measure the steady lean.

    The closed loop tracks with a lag, so the comparison uses the *measured* steady
    ``(a_y, v_x, v_y, phi_dot)`` of the MuJoCo run in ``f_vy_ss``: the lean is what the physics
    needs for the motion that actually happened, whatever the controller's tracking error.
    """
    prm = sim.params
    ramp = 0.5
    cache = {}

    def ref(t):
        # reference motion and its model feedforward (lean and u on a 10 ms grid)
        key = round(t, 2)
        s = min(1.0, key / ramp)
        if key not in cache:
            vy = a_y * key
            th = lean_for(a_y, s * v_x, vy, s * phi_dot, prm)
            cache[key] = (th, steady_input(th, s * v_x, vy, s * phi_dot, prm))
        th, u = cache[key]
        xr = np.zeros(8)
        xr[3] = th
        xr[4] = s * v_x
        xr[6] = s * phi_dot
        xr[5] = a_y * t
        return xr, u

    ctrl = LQRController(prm, REDUCED, ref, q=np.diag([100.0, 100.0, 10.0, 1.0, 1.0]),
                         r=np.diag([1.0, 1.0, 1.0]))
    out = {}
    for name, be in (("mj", sim), ("an", "analytic")):
        t, P, V, _ = closed_loop(be, ctrl, np.zeros(4), np.zeros(4), t_end, dt_ctrl, prm)
        w = t >= t_end - t_window
        A = np.polyfit(t[w], V[w, 1], 1)[0]
        out[name] = (float(np.mean(P[w, 3])), A, float(np.mean(V[w, 0])), float(np.mean(V[w, 1])),
                     float(np.mean(V[w, 2])))
    th, a_m, vx_m, vy_m, pd_m = out["mj"]
    th_ss = lean_for(a_m, vx_m, vy_m, pd_m, prm)
    return LeanResult(case, th, out["an"][0], th_ss, a_m, vx_m, vy_m, pd_m,
                      abs(th - th_ss) / abs(th_ss))


def open_loop_segments(sim: MujocoCMD, n_segments=8, t_seg=0.1, seed=0, dt_ctrl=0.002,
                       tau_scale=0.05):
    """Brax-style check: from sampled states, hold sampled torques on both backends.

    Returns a list of dicts with the max |difference| over the segment of each state
    component (p and v) and the state scale.
    """
    from cmd_env.model import rk4_step

    prm = sim.params
    rng = np.random.default_rng(seed)
    sub = max(1, int(round(dt_ctrl / sim.dt)))
    n = int(round(t_seg / dt_ctrl))
    res = []
    for _ in range(n_segments):
        p0 = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(-0.1, 0.1)])
        v0 = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-1, 1),
                       rng.uniform(-0.3, 0.3)])
        tau = rng.uniform(-tau_scale, tau_scale, prm.n_w)
        sim.set_state(p0, v0)
        pa, va = p0.copy(), v0.copy()
        dmax = np.zeros(8)
        for _k in range(n):
            sim.step(tau, n_substeps=sub)
            pa, va = rk4_step(pa, va, tau, prm, dt_ctrl, substeps=2)
            pm, vm = sim.get_state()
            d = np.concatenate([pm - pa, vm - va])
            d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
            dmax = np.maximum(dmax, np.abs(d))
        res.append({"p0": p0, "v0": v0, "tau": tau, "max_abs_diff": dmax,
                    "final_mujoco": np.concatenate(sim.get_state()),
                    "final_analytic": np.concatenate([pa, va])})
    return res


# ============================================================================ roller transitions
def contact_yaw_torque(sim: MujocoCMD) -> float:
    """Net moment about the vertical through B of all roller--floor contact forces [N m]."""
    import mujoco

    m, d = sim.model, sim.data
    pB = d.xpos[sim.index.pendulum_body]
    tz = 0.0
    f6 = np.zeros(6)
    for k in range(d.ncon):
        c = d.contact[k]
        mujoco.mj_contactForce(m, d, k, f6)
        F = c.frame.reshape(3, 3).T @ f6[:3]  # contact frame -> world: force of geom[0] on geom[1]
        if c.geom[0] != sim.index.floor_geom:
            F = -F  # make it the force on the robot
        r = c.pos - pB
        tz += r[0] * F[1] - r[1] * F[0]
    return float(tz)


@dataclass
class RippleResult:
    n_rollers: int
    shape: str
    v_x: float
    v_y: float
    wheel_rate: float  # |theta_dot| [rad/s]
    f_expected: float  # N |theta_dot| / 2 pi [Hz]
    f_yaw_torque: float
    amp_yaw_torque: float  # amplitude of the dominant line [N m]
    ptp_yaw_torque: float
    f_phi_dot: float
    amp_phi_dot: float
    axle_ptp: float  # [m]
    axle_design_ptp: float  # [m] from the geometry
    rms_theta: float  # pitch jitter [rad]
    amp_yaw_torque_at_roll: float  # amplitude of the yaw torque at the roller-passing line
    amp_phi_dot_at_roll: float
    rms_yaw_torque: float
    contacts_per_wheel: float


def roller_ripple(params, n_rollers: int, v_x: float = 0.2, v_y: float = 0.0,
                  shape: str = "ellipsoid", t_end: float = 3.0, t_window: float = 1.5,
                  dt_ctrl: float = 0.002, phase_seed: int | None = 0, **options):
    """Balance (velocity LQR) at constant ``(v_x, v_y)``; spectrum of the contact yaw torque.

    The analytic model has the contact fixed under each wheel centre; the roller model moves it
    along the roller (``contact_dx``) and jumps at each roller transition, so a yaw torque
    line at the roller-passing frequency ``N |theta_dot| / 2 pi`` is expected. The wheels start
    at random roller phases (``phase_seed``; ``None``: all aligned), as on a real robot.
    """
    sim = MujocoCMD(params, n_rollers=n_rollers, roller_shape=shape, **options)
    if phase_seed is not None:
        rng = np.random.default_rng(phase_seed)
        sim.data.qpos[sim.index.wheel_qpos] = rng.uniform(0, 2 * np.pi / n_rollers, params.n_w)
        sim.set_state(np.zeros(4), np.zeros(4))
    th = lean_for(0.0, v_x, v_y, 0.0, params)
    u = steady_input(th, v_x, v_y, 0.0, params)

    def ref(t):
        s = min(1.0, t / 0.5)
        xr = np.zeros(8)
        xr[3], xr[4], xr[5] = s * th, s * v_x, s * v_y
        return xr, s * u

    ctrl = LQRController(params, REDUCED, ref, q=np.diag([100.0, 100.0, 10.0, 1.0, 1.0]),
                         r=np.eye(3))
    sub = max(1, int(round(dt_ctrl / sim.dt)))
    n = int(round(t_end / sim.dt))
    ts, tz, pd, hz, thp, wr, nc = [], [], [], [], [], [], []
    tau = np.zeros(params.n_w)
    for k in range(n):
        if k % sub == 0:
            p, v = sim.get_state()
            tau = ctrl(sim.time, p, v)
        sim.step(tau)
        if sim.time >= t_end - t_window:
            ts.append(sim.time)
            tz.append(contact_yaw_torque(sim))
            pd.append(sim.sensors.body_velocity()[2])
            hz.append(sim.sensors.base_height())
            thp.append(sim.sensors.pitch())
            wr.append(sim.sensors.wheel_rates_absolute())
            nc.append(sim.data.ncon)
    ts, tz, pd = np.array(ts), np.array(tz), np.array(pd)
    w = float(np.mean(np.abs(wr)))  # measured mean |theta_dot| over wheels and window
    f_roll = n_rollers * w / (2 * np.pi)
    f_t, a_t = dominant_frequency(ts, tz)
    f_p, a_p = dominant_frequency(ts, pd)
    return RippleResult(
        n_rollers, shape, v_x, v_y, w, f_roll, f_t, a_t, float(np.ptp(tz)),
        f_p, a_p, float(np.ptp(hz)), sim.geometries[0].ripple()[1],
        float(np.std(thp)), line_amplitude(ts, tz, f_roll), line_amplitude(ts, pd, f_roll),
        float(np.std(tz)), float(np.mean(nc)) / params.n_w,
    )


def line_amplitude(t, x, f: float, halfwidth: float = 1.5) -> float:
    """Amplitude of ``x(t)`` in a band ``f +- halfwidth`` Hz (largest bin, Hann window)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    win = np.hanning(len(x))
    X = np.abs(np.fft.rfft(x * win)) * 2.0 / np.sum(win)
    fr = np.fft.rfftfreq(len(x), d=float(np.mean(np.diff(t))))
    band = np.abs(fr - f) <= halfwidth
    return float(X[band].max()) if np.any(band) else float("nan")


def strafing_drag(params, n_rollers: int, v_x: float = 0.2, t_end: float = 3.0,
                  t_window: float = 1.5, dt_ctrl: float = 0.002, **options) -> dict:
    """Same torque-level controller (velocity LQR + the analytic feedforward for ``v_x``) on
    both backends; the strafing speed each reaches, and the roller damping power of MuJoCo
    (measured on its hinges) against the analytic model's roller dissipation at the speed
    reached (:func:`analytic_roller_power`, from ``cmd_env.model.friction_matrix``)."""
    th = lean_for(0.0, v_x, 0.0, 0.0, params)
    u = steady_input(th, v_x, 0.0, 0.0, params)

    def ref(t):
        s = min(1.0, t / 0.5)
        xr = np.zeros(8)
        xr[3], xr[4] = s * th, s * v_x
        return xr, s * u

    ctrl = LQRController(params, REDUCED, ref, q=np.diag([100.0, 100.0, 10.0, 1.0, 1.0]),
                         r=np.eye(3))
    t, _, V, _ = closed_loop("analytic", ctrl, np.zeros(4), np.zeros(4), t_end, dt_ctrl, params)
    vx_an = float(np.mean(V[t >= t_end - t_window, 0]))
    sim = MujocoCMD(params, n_rollers=n_rollers, **options)
    sub = max(1, int(round(dt_ctrl / sim.dt)))
    sim.set_state(np.zeros(4), np.zeros(4))
    vx, pw, nc = [], [], []
    tau = np.zeros(params.n_w)
    k = 0
    while sim.time < t_end - 1e-12:
        if k % sub == 0:
            p, v = sim.get_state()
            tau = ctrl(sim.time, p, v)
        sim.step(tau)
        k += 1
        if sim.time >= t_end - t_window:
            # MuJoCo's own roller-hinge power (a measurement, not a model formula): the hinges'
            # damping coefficients (model.dof_damping, = k_vr) times the simulated roller rates
            # squared (Euler integrates the damping implicitly, i.e. on the end-of-step rates)
            rd = sim.index.roller_dof.ravel()
            om = sim.data.qvel[rd]
            pw.append(float(sim.model.dof_damping[rd] @ (om * om)))
            vx.append(sim.get_state()[1][0])
            nc.append(sim.data.ncon)
    vx_mj = float(np.mean(vx))
    p_an = analytic_roller_power(np.array([vx_mj, 0.0, 0.0, 0.0]), params)
    return {"n_rollers": n_rollers, "v_x_analytic": vx_an, "v_x_mujoco": vx_mj,
            "roller_power_mujoco": float(np.mean(pw)), "roller_power_analytic": p_an,
            "contacts_per_wheel": float(np.mean(nc)) / params.n_w}


def analytic_roller_power(v, params) -> float:
    """Power the analytic model dissipates in the rollers at body velocity ``v`` (4,) [W].

    ``-v^T F v`` with ``F = cmd_env.model.friction_matrix`` of ``params`` with the other
    dampings (``k_vw``, ``k_rw``) set to zero and the Rayleigh friction model (the MuJoCo
    model's): the paper's ``sum k_vr Omega_i^2`` with eq (7)'s ``Omega_i``
    (``cmd_env.model.kinematics.roller_rates``; the tests check the two agree).
    """
    v = np.asarray(v, dtype=float)
    F = friction_matrix(params.replace(k_vw=0.0, k_rw=0.0, friction="rayleigh"))
    return float(-v @ F @ v)
