"""The RL-trained policy on the hardware path: the checked-in PPO Balance bundle
(``results/agents/hw-ppo-Balance-seed0``, trained with ``cmd-bench train --algo ppo`` and
exported with ``cmd-bench export sb3 --run``; its README.md says how) at a 10 ms control period
run by the adapter in a 200 Hz loop (every 2nd tick) and a 500 Hz loop (every 5th tick), the
torque held in between (cmd_env/hardware/adapter.py, "Entry period").

Default suite: the artifact itself (provenance, size, numpy == onnxruntime on observations of
its env) and the held-torque schedule tick by tick. Slow: 10 s against ``cmd-bench hw
sim-robot`` over loopback UDP at 200 Hz (numpy runtime) and 500 Hz (onnxruntime), and at
200 Hz with 10 % packet loss and 5 ms jitter; judged on the robot's true state.
"""

import json

import numpy as np
import pytest

from cmd_env.hardware.protocol import Mode

#: Balance: hold the start pose upright. "Balanced": |theta_p| below this [rad] (the env's
#: theta_bar_p is 0.6; a balancing policy at rest leans by ~0.01)
LEAN = 0.1
#: "holds its pose": |x|, |y| [m] and |phi| [rad] of the true state within these over the 10 s
HOLD_XY = 0.2
HOLD_PHI = 0.3
#: with 10 % loss and 5 ms jitter the estimate is held over lost packets and commands arrive up to
#: 3 periods late: larger excursions; "balanced" is then |theta_p| < 0.3 (no fall, far from the
#: 0.8 rad tilt cut-off; the threshold of the controllers' loss test in test_e2e.py)
LEAN_LOSSY = 0.3


def test_the_checked_in_rl_bundle(rl_bundle):
    meta = json.loads((rl_bundle / "metadata.json").read_text())
    assert meta["kind"] == "mlp" and meta["task"] == "Balance" and meta["dt"] == 0.01
    src = meta["source"]
    assert src["kind"] == "cmd-bench train" and src["algo"] == "ppo" and src["timesteps"] >= 500_000
    assert meta["network"]["algorithm"] == "PPO" and meta["network"]["sizes"][:2] == [64, 64]
    assert meta["observation"]["normalization"] is not None  # trained with VecNormalize
    size = sum(f.stat().st_size for f in rl_bundle.rglob("*") if f.is_file())
    assert size <= 1_000_000
    from cmd_env.hardware.runtime import load_bundle

    b_np, b_ort = load_bundle(rl_bundle, "numpy"), load_bundle(rl_bundle, "onnx")
    rng = np.random.default_rng(0)
    lo, hi = np.array(meta["observation"]["low"]), np.array(meta["observation"]["high"])
    X = rng.uniform(np.maximum(lo, -1.0), np.minimum(hi, 1.0), (1000, len(lo))).astype(np.float32)
    one = np.stack([b_np.predict(x)[0] for x in X])
    np.testing.assert_allclose(one, b_ort.predict(X)[0], rtol=0, atol=1e-5)


def test_a_10ms_policy_in_a_200hz_loop_runs_every_second_tick(link, rest, rl_bundle):
    ln = link(bundle=rl_bundle, reference=(0.0, 0.0, 0.0), rate_hz=200)
    ad = ln.adapter
    assert ad.policy_every == 2
    ln.warm(theta=0.03)  # the first RUN tick runs the entry
    assert ad.stats["entry_calls"] == 1
    taus = []
    for i in range(8):
        c = ln.tick([rest(ln.k, ln.dt, 0.03 + 0.01 * i)])  # a changing lean: a changing action
        assert c.mode == Mode.RUN
        taus.append(c.tau)
    assert ad.stats["entry_calls"] == 5  # ticks 0, 2, 4, 6, 8 after the first RUN tick (taus[1, 3, 5, 7])
    # the commanded torque changes only at entry ticks and is held in between (the safety
    # layer's rate limit, 200 N m/s x 5 ms = 1 N m per tick, does not bind for these torques)
    for j in (2, 4, 6):
        np.testing.assert_array_equal(taus[j], taus[j - 1])
        assert not np.array_equal(taus[j + 1], taus[j])
    with pytest.raises(ValueError, match="rate_hz"):
        link(bundle=rl_bundle, rate_hz=150)  # not an integer multiple of 100 Hz


def _run_10s(sim_robot, rl_bundle, hw, hz, *flags, runtime="numpy"):
    robot = sim_robot("--rate", str(hz), *flags)
    ad, s = hw.run_adapter(rl_bundle, robot.address, 10.0, [(0.0, (0.0, 0.0, 0.0))], runtime=runtime, rate_hz=hz)
    sim = robot.finish()
    meta, header, rows = hw.log_array(ad)
    assert meta["task"] == "Balance" and float(meta["dt"]) == 1.0 / hz and float(meta["entry_dt"]) == 0.01
    assert meta["state"] == "truth" and rows.shape == (10 * hz - 1, 16)
    assert s["latched"] is None and not s["estopped"] and not sim["fell_while_running"]
    assert s["entry_calls"] == 1000  # 10 s of a 10 ms policy
    summary = dict(max_abs_theta_p=float(np.abs(rows[:, 4]).max()), max_abs_xy=float(np.abs(rows[:, 1:3]).max()),
                   max_abs_phi=float(np.abs(rows[:, 3]).max()), final_p=rows[-1, 1:5].round(4).tolist(),
                   missed_deadlines=s["timing"]["missed_deadlines"], scheduler=s["scheduler"])
    print(f"RL policy at {hz} Hz {' '.join(flags)}: {json.dumps(summary)}")
    return ad, s, sim, rows


@pytest.mark.slow
@pytest.mark.parametrize("hz", [200, 500])
def test_rl_policy_10s_balances_and_holds_its_pose(sim_robot, rl_bundle, hw, hz):
    """Default robot config (gyro/accel/encoder noise, gyro bias, 4096-count encoders)."""
    ad, s, sim, rows = _run_10s(sim_robot, rl_bundle, hw, hz, runtime="numpy" if hz == 200 else "onnx")
    assert np.abs(rows[:, 4]).max() < LEAN
    assert np.abs(rows[:, 1:3]).max() < HOLD_XY and np.abs(rows[:, 3]).max() < HOLD_PHI


@pytest.mark.slow
def test_rl_policy_balances_with_10pc_loss_and_5ms_jitter(sim_robot, rl_bundle, hw):
    ad, s, sim, rows = _run_10s(sim_robot, rl_bundle, hw, 200, "--loss", "0.1", "--jitter", "0.005", "--seed", "4")
    assert sim["sensor_lost"] > 0.07 * sim["ticks"] and sim["commands_lost"] > 0.07 * s["ticks"]
    assert np.abs(rows[:, 4]).max() < LEAN_LOSSY
    assert np.abs(rows[:, 1:3]).max() < HOLD_XY
