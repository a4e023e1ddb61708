"""The robot side imports neither torch nor stable-baselines3 (a subprocess with both blocked)."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

BLOCK = textwrap.dedent("""
    import sys
    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("torch", "stable_baselines3"):
                raise ImportError(f"{name} is blocked on the robot side")
            return None
    sys.meta_path.insert(0, Block())
""")


def test_runtime_and_adapter_import_and_run_without_torch(tmp_path, bs_bundle_200):
    torch = pytest.importorskip("torch")
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    from agents.export import export_sb3

    del torch
    model = sb3.PPO("MlpPolicy", gym.make("cmd_env/BodyVelocity-v0"), seed=0, device="cpu")
    mlp = export_sb3(model, "cmd_env/BodyVelocity-v0", tmp_path / "mlp")
    obs = [0.01, 0.0, 0.1, 0.2, 0.0, 0.0, 0.3, 0.0, -0.1, 0.1, 0.0]
    expected = model.predict(obs, deterministic=True)[0].tolist()
    script = BLOCK + textwrap.dedent(f"""
        import json
        import numpy as np
        from cmd_env.hardware import adapter, cli, estimator, protocol, runtime, safety, simrobot, transport
        out = {{}}
        for runtime_name in ("numpy", "onnx"):
            b = runtime.load_bundle({str(mlp)!r}, runtime_name)
            out[runtime_name] = b.predict(np.array({obs}, dtype=np.float32))[0].tolist()
        c = runtime.load_bundle({str(bs_bundle_200)!r})
        out["controller"] = c.predict(c.observe(np.zeros(4), np.zeros(4), (0.0, 0.3, 0.0)))[0].tolist()
        out["blocked"] = [m for m in ("torch", "stable_baselines3") if m in sys.modules]
        print(json.dumps(out))
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       env=dict(os.environ, OMP_NUM_THREADS="1"), timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["blocked"] == []
    for k in ("numpy", "onnx"):
        assert max(abs(a - b) for a, b in zip(out[k], expected)) <= 1e-5
    assert len(out["controller"]) == 4


def test_the_block_really_blocks():
    r = subprocess.run([sys.executable, "-c", BLOCK + "import torch"], capture_output=True, text=True)
    assert r.returncode != 0 and "blocked on the robot side" in r.stderr
