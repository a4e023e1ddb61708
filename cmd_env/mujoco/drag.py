"""Where the roller model's drag goes: open-loop yaw and a power decomposition (issue #10).

Two measurements of the MuJoCo roller model against the analytic model's closed forms:

* :func:`open_loop_yaw` -- steady turning rate per torque. In the analytic model pure yaw
  spins no roller (eq (7): ``Omega_i = v_x / (r_r sin alpha_i)``), so the wheel torques
  ``tau_i = (k_vw + k_rw) theta_dot_i`` with ``theta_dot = J (0, 0, phi_dot_0)`` (eq (8)) hold
  ``phi_dot_0`` for ever (``cmd_env.model.rhs`` gives ``v_dot = 0`` there; tested): the steady
  rate per torque is ``phi_dot_ss = tau_i / ((k_vw + k_rw) J_i,phi)``. MuJoCo gets the same
  constant torques, from the same state, with the pendulum held upright; any extra turning drag
  shows as ``phi_dot`` relaxing below ``phi_dot_0``.
* :func:`power_decomposition` -- steady motion (wheels servoed to eq (8), pendulum held upright,
  as :func:`cmd_env.mujoco.fidelity.steady_motion`), with every physics step's power split into
  the motors' input and where it goes: wheel-hinge damping (``k_vw``), the ``k_rw`` ground
  torque, roller-hinge damping (``k_vr``), suspension damping, the contacts' normal and
  friction components (``efc_force . J qvel`` of each contact's rows at the mid-step velocity;
  friction split by whether the wheel had one contact or several at that step), the external
  hand holding the pendulum, the spin the massless-roller emulation sets on free rollers, and
  the kinetic + potential energy change. The balance closes to ~1e-3 W (the test checks it):
  nothing is missing from the account. ``power_analytic`` is eq (7)/(8)'s Rayleigh dissipation.

How it was used (docs/mujoco.md "Turning drag"): turning on the spot at 6 rad/s the motors
put in 0.49 W against the analytic 0.26 W; 0.21 W of the excess was contact friction on the
wheel-steps (3 % of them) where a wheel touched the floor with two rollers at once -- the
overlapping barrels around a roller hand-over, ~12 mm apart along the axle, whose floor
velocities differ by ``phi_dot * 12 mm`` when turning, so one of them scrubs at ``mu N``.
``MujocoOptions.wheel_contacts="deepest"`` (one contact per wheel) removes it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import mujoco

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams
from cmd_env.model.kinematics import inverse_kinematics, roller_rates
from cmd_env.mujoco import _fast
from cmd_env.mujoco.checks import hold_upright
from cmd_env.mujoco.sim import _STAGE_POS, MujocoCMD

#: keys of :func:`power_decomposition`'s power terms [W] (sources positive, sinks positive)
POWER_TERMS = ("motor", "wheel_damping", "k_rw", "roller_damping", "suspension", "contact_normal",
               "contact_friction", "contact_friction_multi", "hold", "roller_spin_set", "energy_rate")


def yaw_torques(params: CMDParams, phi_dot: float) -> np.ndarray:
    """Wheel torques [N m] (n_w,) that hold pure yaw at ``phi_dot`` in the analytic model:
    ``(k_vw + k_rw) J (0, 0, phi_dot)`` (no roller spins in pure yaw, eq (7))."""
    return (params.k_vw + params.k_rw) * inverse_kinematics(np.array([0.0, 0.0, float(phi_dot)]), params)


def open_loop_yaw(params: CMDParams, phi_dot0: float, t_end: float = 20.0, **options) -> dict:
    """MuJoCo from pure yaw at ``phi_dot0`` under the analytic steady torques (held upright).

    Returns ``t`` (n,), ``phi_dot`` (n,), ``tau`` and ``phi_dot_ss`` (the analytic closed form:
    ``phi_dot0``), ``phi_dot_end`` (mean over the last quarter) and ``rate_per_torque_ratio``
    (``phi_dot_end / phi_dot0``: MuJoCo's steady turning rate per torque over the analytic one).
    """
    sim = MujocoCMD(params, **options)
    tau = yaw_torques(params, phi_dot0)
    sim.set_state(np.zeros(4), np.array([0.0, 0.0, float(phi_dot0), 0.0]))
    n = int(round(t_end / sim.dt))
    t, w = np.empty(n), np.empty(n)
    for k in range(n):
        hold_upright(sim)
        sim.step(tau)
        t[k], w[k] = sim.time, sim.get_state()[1][2]
    end = w[t >= 0.75 * t_end].mean()
    return dict(t=t, phi_dot=w, tau=tau, phi_dot_ss=float(phi_dot0), phi_dot_end=float(end),
                rate_per_torque_ratio=float(end / phi_dot0))


def power_decomposition(params: CMDParams, body_vel, t_end: float = 0.8, t_skip: float = 0.3,
                        **options) -> dict:
    """Mean powers [W] of steady ``body_vel`` (wheels servoed, pendulum held upright).

    Returns :data:`POWER_TERMS` (``contact_friction_multi``: the part of ``contact_friction``
    on wheel-steps with two or more roller contacts on that wheel), ``balance`` (inputs minus
    sinks minus the energy rate: ~0), ``power_analytic`` (eq (7)/(8)'s dissipation),
    ``contacts_per_wheel`` (mean), ``share_multi`` (share of wheel-steps with >= 2 contacts)
    and ``measured`` (mean body velocity). The physics step is :class:`MujocoCMD`'s own
    (``advance``'s split ``mj_step``, contact selection, pre-step), unrolled to read the
    constraint forces before the integrator.
    """
    from cmd_env.mujoco.fidelity import analytic_dissipation

    sim = MujocoCMD(params, **options)
    m, d, idx = sim.model, sim.data, sim.index
    if sim._centred:
        raise ParameterError("wheel_contacts", "centred",
                             "'all' or 'deepest' (the decomposition splits roller contacts; the centred "
                             "wheel's roller drag is a force on the wheel, compare motor power with "
                             "fidelity.steady_motion)")
    if sim._flags and not sim._current:
        raise ParameterError("roller_contacts", sim.options.roller_contacts,
                             "'current' (the decomposition reads the current step's contacts)")
    cmd = np.asarray(body_vel, dtype=float)
    wf = inverse_kinematics(cmd, params)
    sim.set_state(np.zeros(4), np.r_[cmd, 0.0])
    kp, ki, dt = 0.05, 50.0, sim.dt
    integ = np.zeros(params.n_w)
    rd, wd, sd = idx.roller_dof.ravel(), idx.wheel_dof, idx.susp_dof
    nr = idx.n_rollers
    i_ax = m.body_inertia[sim._roller_body, 0]
    acc = dict.fromkeys(POWER_TERMS, 0.0)
    counts, vel = [], []
    e0 = t0 = None
    v6 = np.zeros(6)
    n_meas = 0
    for k in range(int(round(t_end / dt))):
        err = wf - sim.sensors.wheel_rates_absolute()
        integ += err * dt
        hold_upright(sim)
        d.ctrl[idx.actuators] = np.clip(kp * err + ki * kp * integ, -params.tau_max, params.tau_max)
        sim._check_contacts()
        mujoco.mj_checkPos(m, d)
        mujoco.mj_checkVel(m, d)
        mujoco.mj_fwdPosition(m, d)
        if sim._one:
            sim._select_contacts()
        mujoco.mj_sensorPos(m, d)
        if d.ncon and sim._cview is None:
            sim._check_contacts()
        om0 = d.qvel[rd].copy()
        if sim._flags:
            _fast.pre_step(d.ncon, sim._cgeom, sim._cpos, *sim._args)
        om1 = d.qvel[rd].copy()
        mujoco.mj_forwardSkip(m, d, _STAGE_POS, 0)
        meas = k * dt >= t_skip
        if meas and e0 is None:
            mujoco.mj_energyPos(m, d)
            mujoco.mj_energyVel(m, d)
            e0, t0 = float(d.energy.sum()), d.time
        v_old = d.qvel.copy()
        mujoco.mj_checkAcc(m, d)
        sim._integrate(m, d)
        sim._track_heading()
        if not meas:
            continue
        n_meas += 1
        v_new = d.qvel
        q = 0.5 * (v_old + v_new)  # mid-step velocity (the Euler step's work on the system)
        efc_vel = np.zeros(d.nefc)
        mujoco.mj_mulJacVec(m, d, efc_vel, q)
        acc["roller_spin_set"] += float(np.sum(0.5 * i_ax * (om1**2 - om0**2))) / dt
        acc["motor"] += float(d.actuator_force[idx.actuators] @ q[wd])
        # implicit joint damping: force at the new velocity
        acc["wheel_damping"] += float(np.sum(m.dof_damping[wd] * q[wd] * v_new[wd]))
        acc["roller_damping"] += float(np.sum(m.dof_damping[rd] * q[rd] * v_new[rd]))
        if len(sd):
            acc["suspension"] += float(np.sum(m.dof_damping[sd] * q[sd] * v_new[sd]))
        for b in list(idx.wheel_bodies) + [idx.pendulum_body]:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, int(b), v6, 0)
            pw = -float(d.xfrc_applied[b, 3:6] @ v6[:3])  # as a sink
            acc["hold" if b == idx.pendulum_body else "k_rw"] += pw
        per_wheel = np.zeros(params.n_w, dtype=int)
        rows = []
        for c in range(d.ncon):
            g = d.contact.geom[c]
            r = max(sim._geom_roller[g[0]], sim._geom_roller[g[1]])
            if r < 0:
                continue
            per_wheel[r // nr] += 1
            rows.append((r // nr, int(d.contact.efc_address[c]), int(d.contact.dim[c])))
        counts.append(per_wheel)
        for w, a, dim in rows:  # elliptic cones: row a normal, a+1.. friction
            acc["contact_normal"] -= float(d.efc_force[a] * efc_vel[a])
            pf = -float(d.efc_force[a + 1:a + dim] @ efc_vel[a + 1:a + dim])
            acc["contact_friction"] += pf
            if per_wheel[w] > 1:
                acc["contact_friction_multi"] += pf
        vel.append(sim.get_state()[1][:3])
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    out = {k: v / n_meas for k, v in acc.items()}
    out["energy_rate"] = (float(d.energy.sum()) - e0) / (d.time - t0)
    sinks = ("wheel_damping", "k_rw", "roller_damping", "suspension", "contact_normal", "contact_friction", "hold")
    out["balance"] = out["motor"] + out["roller_spin_set"] - sum(out[k] for k in sinks) - out["energy_rate"]
    out["power_analytic"] = analytic_dissipation(cmd, params)
    c = np.array(counts)
    out["contacts_per_wheel"] = float(c.mean())
    out["share_multi"] = float(np.mean(c >= 2))
    out["measured"] = np.mean(vel, axis=0)
    return out


def yaw_torque_at_wheel_phase(params: CMDParams, body_vel, phase: float, t_end: float = 0.8,
                              t_skip: float = 0.3, **options) -> dict:
    """Mean generalised forces ``J^T tau`` (x, y, phi) [N, N, N m] that hold ``body_vel`` with
    the wheels servoed (pendulum held upright), starting with every wheel at angle ``phase``
    [rad], and the analytic model's closed form at that steady velocity, the gradient of eq
    (7)/(8)'s Rayleigh dissipation: ``(k_vw + k_rw) J^T J v + k_vr R^T R v`` (``theta_dot = J v``,
    ``Omega = R v``). With a wheel standing still (e.g. ``(1, 1, 0)``: the
    ``alpha = -45 deg`` pair) its contact stays where ``phase`` put it on the roller, so the
    yaw component shows the off-centre contact's moment (docs/mujoco.md "Turning drag")."""
    sim = MujocoCMD(params, **options)
    cmd = np.asarray(body_vel, dtype=float)
    J = np.array([inverse_kinematics(e, params) for e in np.eye(3)]).T
    wf = J @ cmd
    sim.data.qpos[sim.index.wheel_qpos] = float(phase)
    sim.set_state(np.zeros(4), np.r_[cmd, 0.0])  # keeps the wheel angles
    integ = np.zeros(params.n_w)
    q = []
    for k in range(int(round(t_end / sim.dt))):
        err = wf - sim.sensors.wheel_rates_absolute()
        integ += err * sim.dt
        hold_upright(sim)
        sim.step(np.clip(0.05 * err + 2.5 * integ, -params.tau_max, params.tau_max))
        if k * sim.dt >= t_skip:
            q.append(J.T @ sim.applied_torque())
    R = np.array([roller_rates(e, params) for e in np.eye(3)]).T
    q_an = (params.k_vw + params.k_rw) * (J.T @ wf) + params.k_vr * (R.T @ (R @ cmd))
    return dict(Q=np.mean(q, axis=0), Q_analytic=q_an)


def handover_jumps(params: CMDParams, phi_dot0: float, t_end: float = 1.5, t_skip: float = 0.2,
                   **options) -> dict:
    """Wheel-rate jumps at the roller hand-overs while turning, measured and predicted.

    A model with one roller contact per wheel (``wheel_contacts="deepest"``) is spun up from pure
    yaw at ``phi_dot0`` under the analytic steady torques (:func:`yaw_torques`, pendulum held
    upright). Each wheel's contact runs along its roller and jumps back by ``Ddx`` along the axle
    at every hand-over (docs/mujoco.md "Turning drag"). Eq (5)'s no-slip condition holds at the
    contact, i.e. at ``l_i + dx`` instead of ``l_i``, so the wheel rate it allows (eq (8) with
    that lever) jumps with the contact: predicted ``Dtheta_dot_i = J_i(l_i + dx_after) v -
    J_i(l_i + dx_before) v`` (``phi_dot Ddx / r_w`` in size for pure yaw), an impact that
    dissipates ``~1/2 I_wx Dtheta_dot^2`` per hand-over -- the turning drag the analytic model
    (contact fixed under the wheel centre) does not have.

    Returns ``predicted`` and ``measured`` (n_jumps,) [rad/s] (measured: the wheel's mean rate
    over physics steps 2-4 after the jump minus steps 2-4 before it), ``wheel`` (n_jumps,),
    ``ddx`` (n_jumps,) [m], ``phi_dot`` (the mean rate) and ``jumps_per_s`` per wheel."""
    if options.get("wheel_contacts") != "deepest":
        raise ParameterError("wheel_contacts", options.get("wheel_contacts", "all"),
                             "'deepest' (one contact per wheel: a hand-over is a jump of that contact)")
    sim = MujocoCMD(params, **options)
    m, d = sim.model, sim.data
    wheel_of = {g: int(r) // sim.index.n_rollers for g, r in enumerate(sim._geom_roller) if r >= 0}
    wb = sim.index.wheel_bodies
    tau = yaw_torques(params, phi_dot0)
    sim.set_state(np.zeros(4), np.array([0.0, 0.0, float(phi_dot0), 0.0]))
    n = int(round(t_end / sim.dt))
    dx = np.full((n, params.n_w), np.nan)
    rates = np.empty((n, params.n_w))
    vel = np.empty((n, 3))
    for k in range(n):
        hold_upright(sim)
        sim.step(tau)
        for j in range(d.ncon):  # the contacts of this step's position stage (one per wheel)
            c = d.contact[j]
            w = wheel_of.get(int(c.geom1), wheel_of.get(int(c.geom2)))
            if w is not None:
                b = wb[w]
                dx[k, w] = (c.pos - d.xpos[b]) @ d.xmat[b].reshape(3, 3)[:, 0]
        rates[k] = sim.sensors.wheel_rates_absolute()
        vel[k] = sim.get_state()[1][:3]
    k0 = int(round(t_skip / sim.dt))
    pred, meas, wheel, ddx = [], [], [], []
    counts = np.zeros(params.n_w)
    l0 = np.asarray(params.l, dtype=float)
    for w in range(params.n_w):
        jumps = np.where(np.abs(np.diff(dx[:, w])) > 0.5 * np.nanmax(np.abs(dx[:, w])))[0]
        jumps = jumps[(jumps >= k0 + 4) & (jumps < n - 5)]
        counts[w] = len(jumps) / ((n - k0) * sim.dt)
        for k in jumps:
            ks = (k, k + 1)
            lev = []
            for kk in ks:
                l = l0.copy()
                l[w] += dx[kk, w]
                lev.append(inverse_kinematics(vel[kk], dataclasses.replace(params, l=tuple(l)))[w])
            pred.append(lev[1] - lev[0])
            meas.append(rates[k + 3:k + 6, w].mean() - rates[k - 3:k, w].mean())
            wheel.append(w)
            ddx.append(dx[k + 1, w] - dx[k, w])
    return dict(predicted=np.array(pred), measured=np.array(meas), wheel=np.array(wheel), ddx=np.array(ddx),
                phi_dot=float(vel[k0:, 2].mean()), jumps_per_s=counts)
