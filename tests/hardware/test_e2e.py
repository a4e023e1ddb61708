"""End to end over loopback UDP: the adapter (this process, real time) against the simulated robot
(``cmd-bench hw sim-robot`` in a subprocess). Balance and tracking are judged on the true state
the robot reports (the log's ``# state: truth``) against the reference schedule.

Default suite: one 2 s run at 200 Hz (backstepping) that also checks the real-time watchdog
(the robot process is frozen with SIGSTOP near the end). The 10 s runs are ``slow``.
"""

import os
import signal
import threading

import numpy as np
import pytest

from cmd_env.hardware.protocol import Mode

# balance, then forward, then sideways + forward + turning, then stop (BodyVelocity reference)
SCHEDULE_10S = [(0.0, (0.0, 0.0, 0.0)), (1.0, (0.0, 0.3, 0.0)), (4.0, (0.2, 0.3, 0.5)), (7.0, (0.0, 0.0, 0.0))]
#: "balanced": |theta_p| stays below this [rad] -- inside the controllers' lean bound theta_bar_p = 0.4
#: (the step to 0.3 m/s leans the robot by ~0.1-0.2 rad, more when this shared machine delays the loop)
LEAN = 0.35
COLS_V = [5, 6, 7]  # v_x, v_y, phi_dot in the log rows
HEADER = ["t", "x", "y", "phi", "theta_p", "v_x", "v_y", "phi_dot", "theta_p_dot", "ref_0", "ref_1", "ref_2",
          "tau_0", "tau_1", "tau_2", "tau_3"]


def check_log(hw, adapter, dt, n_rows):
    meta, header, rows = hw.log_array(adapter)
    assert meta["format"] == "cmd-bench-log/1" and meta["task"] == "BodyVelocity"
    assert float(meta["dt"]) == dt and meta["n_w"] == "4" and meta["state"] == "truth"
    assert header == HEADER
    assert rows.shape == (n_rows, 16)
    np.testing.assert_allclose(np.diff(rows[:, 0]), dt, rtol=1e-9)
    assert np.all(np.abs(rows[:, 12:]) <= 1.0)
    return rows


def check_tracking(hw, rows, tol_v=0.05, tol_w=0.1):
    """Mean velocity over the last second of each 3 s segment within tolerance of the reference."""
    for t0, ref in SCHEDULE_10S[1:]:
        got = hw.segment_mean(rows, t0 + 2.0, t0 + 3.0, COLS_V)
        assert abs(got[0] - ref[0]) < tol_v and abs(got[1] - ref[1]) < tol_v and abs(got[2] - ref[2]) < tol_w, \
            (t0, got, ref)


def test_backstepping_200hz_2s_and_realtime_watchdog(sim_robot, bs_bundle_200, hw):
    robot = sim_robot("--rate", "200")
    schedule = [(0.0, (0.0, 0.0, 0.0)), (0.3, (0.0, 0.3, 0.0))]
    frozen = {}

    def hook(t, ad):  # called once per second of adapter time: freeze the robot ~0.8 s later
        if ad.run_k is not None and not frozen:
            frozen["timer"] = threading.Timer(0.8, lambda: os.kill(robot.proc.pid, signal.SIGSTOP))
            frozen["timer"].start()

    ad, s = hw.run_adapter(bs_bundle_200, robot.address, 2.0, schedule, keep_commands=True, hook=hook)
    frozen["timer"].join()
    os.kill(robot.proc.pid, signal.SIGCONT)
    sim = robot.finish()
    rows = check_log(hw, ad, 0.005, 399)
    pre = rows[rows[:, 0] <= 1.4]
    assert not sim["fell_while_running"] and np.abs(pre[:, 4]).max() < LEAN
    assert abs(hw.segment_mean(rows, 1.1, 1.4, [6])[0] - 0.3) < 0.08  # v_y on its way to 0.3 m/s
    # watchdog: the robot stopped sending; the first zero-torque command follows the tick that used
    # the last sensor packet by 2 periods (+ the loop's lateness on this shared machine), then all zero
    assert frozen and ad.safety.stats["watchdog"] > 0
    t_last = ad.last_sensor_wall  # start of tick j, the last one that had a new sensor packet
    after = [(t, m, tau) for t, m, tau in ad.commands if t > t_last]  # tick j's own command first
    first_zero = next(i for i, (_, m, tau) in enumerate(after) if m == Mode.IDLE and not tau.any())
    assert first_zero == 2  # tick j+1 (one period without a packet) still runs, tick j+2 is zero
    assert after[1][1] == Mode.RUN
    assert after[first_zero][0] - t_last <= 2 * ad.dt + 0.004
    assert all(m == Mode.IDLE and not tau.any() for _, m, tau in after[first_zero:])


def _run_10s(sim_robot, bundle, hw, hz, *flags, runtime="numpy"):
    robot = sim_robot("--rate", str(hz), *flags)
    ad, s = hw.run_adapter(bundle, robot.address, 10.0, SCHEDULE_10S, runtime=runtime)
    sim = robot.finish()
    rows = check_log(hw, ad, 1.0 / hz, int(10 * hz) - 1)
    assert s["latched"] is None and not s["estopped"] and not sim["fell_while_running"]
    return ad, s, sim, rows


@pytest.mark.slow
@pytest.mark.parametrize("hz", [200, 500])
def test_backstepping_10s_balances_and_tracks(sim_robot, bs_bundle_200, bs_bundle_500, hw, hz):
    bundle = bs_bundle_200 if hz == 200 else bs_bundle_500
    ad, s, sim, rows = _run_10s(sim_robot, bundle, hw, hz)
    assert np.abs(rows[:, 4]).max() < LEAN
    check_tracking(hw, rows)


def lqr_teacher_segments(hz):
    """Per-segment mean body velocity over the last second of each segment of SCHEDULE_10S for
    the LQR baseline itself, in process (exact state, no link, rk4_step at the same rate): what
    the behaviour-cloned network should reproduce. (The LQR velocity loop is slow -- ~2 s time
    constant -- so the segment means are not the references.)"""
    from baselines.config import load_gains
    from baselines.lqr import LQRController
    from cmd_env.model import CMDParams, rk4_step

    par = CMDParams.paper()
    dt = 1.0 / hz
    c = LQRController(par, load_gains("lqr", {"dt": dt}))
    p, v = np.zeros(4), np.zeros(4)
    means = []
    starts = [t for t, _ in SCHEDULE_10S] + [10.0]
    for (t0, ref), t1 in zip(SCHEDULE_10S, starts[1:]):
        c.set_reference(ref)
        vs = []
        for k in range(int(round((t1 - t0) / dt))):
            p, v = rk4_step(p, v, np.asarray(c.control(np.r_[p, v])), par, dt, 2)
            if t0 + (k + 1) * dt > t1 - 1.0:
                vs.append(v[:3])
        means.append((t0, np.mean(vs, axis=0)))
    return means[1:]


@pytest.mark.slow
@pytest.mark.parametrize("hz", [200, 500])
def test_distilled_mlp_10s_balances_and_tracks(sim_robot, bc_bundles, hw, hz):
    """The behaviour-cloned LQR network (an MLP bundle; numpy runtime at 200 Hz, onnxruntime at
    500 Hz) over UDP follows the velocities its teacher, the LQR baseline, reaches in process."""
    ad, s, sim, rows = _run_10s(sim_robot, bc_bundles[hz], hw, hz, runtime="numpy" if hz == 200 else "onnx")
    assert np.abs(rows[:, 4]).max() < LEAN
    for t0, want in lqr_teacher_segments(hz):
        got = hw.segment_mean(rows, t0 + 2.0, t0 + 3.0, COLS_V)
        assert np.all(np.abs(got - want) < [0.04, 0.04, 0.1]), (t0, got, want)


@pytest.mark.slow
@pytest.mark.parametrize("entry", ["backstepping", "mlp"])
def test_balances_with_10pc_loss_and_5ms_jitter(sim_robot, bs_bundle_200, bc_bundles, hw, entry):
    bundle = bs_bundle_200 if entry == "backstepping" else bc_bundles[200]
    ad, s, sim, rows = _run_10s(sim_robot, bundle, hw, 200, "--loss", "0.1", "--jitter", "0.005", "--seed", "4")
    assert sim["sensor_lost"] > 0.07 * sim["ticks"] and sim["commands_lost"] > 0.07 * s["ticks"]
    assert np.abs(rows[:, 4]).max() < 0.3  # balanced (no fall; the tilt cut-off at 0.8 never fired)


@pytest.mark.slow
def test_tilt_cutoff_latches_end_to_end(sim_robot, bc_bundles, hw):
    """A cut-off below the lean the forward reference needs: the motors latch off, the robot falls
    with the motors off, and the adapter never commands torque again."""
    from cmd_env.hardware.safety import SafetyConfig

    robot = sim_robot("--rate", "200")
    ad, s = hw.run_adapter(bc_bundles[200], robot.address, 3.0, [(0.0, (0.0, 0.0, 0.0)), (0.5, (0.0, 0.4, 0.0))],
                           keep_commands=True, safety=SafetyConfig(tilt_cutoff=0.02))
    sim = robot.finish()
    assert s["latched"] and "tilt" in s["latched"]
    modes = [m for _, m, _ in ad.commands]
    i = modes.index(Mode.RUN)
    j = i + modes[i:].index(Mode.IDLE)
    assert all(m == Mode.IDLE and not tau.any() for _, m, tau in ad.commands[j:])
    assert sim["fallen"] and not sim["fell_while_running"]


@pytest.mark.slow
def test_estop_end_to_end(sim_robot, bs_bundle_200, hw):
    robot = sim_robot("--rate", "200")
    ad, s = hw.run_adapter(bs_bundle_200, robot.address, 2.0, [(0.0, (0.0, 0.0, 0.0))], keep_commands=True,
                           estop_at=1.0)
    sim = robot.finish()
    assert s["estopped"] and sim["estopped"]
    modes = [m for _, m, _ in ad.commands]
    j = modes.index(Mode.ESTOP)
    assert all(m == Mode.ESTOP and not tau.any() for _, m, tau in ad.commands[j:])


@pytest.mark.slow
def test_mujoco_backend_balances(sim_robot, bs_bundle_200, hw):
    pytest.importorskip("mujoco")
    robot = sim_robot("--rate", "200", "--backend", "mujoco")
    ad, s = hw.run_adapter(bs_bundle_200, robot.address, 5.0, [(0.0, (0.0, 0.0, 0.0)), (1.0, (0.0, 0.3, 0.0))])
    sim = robot.finish()
    _, _, rows = hw.log_array(ad)
    assert ad.backend == "mujoco" and s["latched"] is None and not sim["fell_while_running"]
    assert np.abs(rows[:, 4]).max() < LEAN
    assert abs(hw.segment_mean(rows, 4.0, 5.0, [6])[0] - 0.3) < 0.08
