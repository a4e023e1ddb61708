"""Robot-side runtime of an exported bundle: numpy (and optionally onnxruntime), never torch or
stable-baselines3 (tests/hardware/test_runtime_imports.py imports this module with torch and
SB3 blocked).

A bundle is a directory written by :mod:`agents.export`::

    metadata.json   format "cmd-bench-bundle/1"; kind "mlp" | "backstepping" | "lqr"; env_id,
                    task, dt, n_w, params, constraint_spec, observation layout, action, commit
    weights.npz     (mlp) the actor's layers W<i>, b<i> (float32), as trained
    policy.onnx     (mlp) the same actor as an ONNX graph (normalisation and squash included)

:func:`load_bundle` returns a :class:`BundlePolicy` (the ``Policy`` protocol of
:mod:`baselines.policy`: ``predict(obs, state=None, episode_start=None, deterministic=True)
-> (action, None)``, ``reset()``, ``dt``) with two helpers the hardware loop uses:

* ``observe(p, v, reference) -> obs``: the entry's observation from a state estimate and the
  task reference: the env's observation (SENSOR_SPEC then the task part, by the task's own
  compiled observation kernel, clipped to the observation bounds, float32; the privileged
  part, if the policy was trained with one, is filled from the estimate) -- for MLP and
  controller bundles alike (the benchmark's rule: every entry sees the same observation).
  A controller bundle decodes it with the harness's decoder
  (:class:`cmd_env.evaluation.entries.ObservationDecoder`, the layout choice ``_layout``), so
  on the robot and in ``cmd-bench eval --entry bundle:DIR`` its controller gets the same input.
  (Controller bundles written before this layout, ``observation.layout: "state"``, take
  ``[p, v, reference]``.)
* ``torque(action) -> tau`` [N m]: MLP bundles map the normalised action ``a`` to
  ``a * tau_max`` (``action_mode="torque"``, the only mode exported); controllers return
  torques already.

The MLP forward pass: ``x = clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)`` (only
with VecNormalize statistics), the hidden layers, the output layer, then ``tanh`` and the
affine map ``low + (a + 1) (high - low) / 2`` for squashed actors (SAC/TD3), or
``clip(a, low, high)`` otherwise (PPO/A2C) -- what SB3's ``predict`` does.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cmd_env.errors import CMDError, MissingDependencyError, ParameterError, StateShapeError

BUNDLE_FORMAT = "cmd-bench-bundle/1"
KINDS = ("mlp", "backstepping", "lqr")
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "identity")


class BundleError(CMDError, ValueError):
    """A bundle directory that is missing, incomplete or inconsistent (the message says what)."""


def _act(name: str, x: np.ndarray, alpha: float) -> np.ndarray:
    if name == "tanh":
        return np.tanh(x)
    if name == "relu":
        return np.maximum(x, 0.0)
    if name == "elu":
        return np.where(x > 0, x, alpha * np.expm1(np.minimum(x, 0.0)))
    if name == "leaky_relu":
        return np.where(x > 0, x, alpha * x)
    return x


def read_metadata(path) -> dict:
    path = Path(path)
    meta_path = path / "metadata.json"
    if not meta_path.is_file():
        raise BundleError(f"{path} is not a bundle: {meta_path.name} missing (write one with `cmd-bench export`)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise BundleError(f"{meta_path}: unreadable metadata ({e})") from None
    if meta.get("format") != BUNDLE_FORMAT:
        raise BundleError(f"{meta_path}: format {meta.get('format')!r}, this runtime reads {BUNDLE_FORMAT!r}")
    if meta.get("kind") not in KINDS:
        raise BundleError(f"{meta_path}: kind {meta.get('kind')!r}, expected one of {KINDS}")
    return meta


def params_from_metadata(meta: dict):
    from cmd_env.model import CMDParams

    try:
        return CMDParams(**meta["params"])
    except (KeyError, TypeError) as e:
        raise BundleError(f"bundle params unusable: {e}") from None


class BundlePolicy:
    """Base of the bundle runtimes (see the module docstring)."""

    def __init__(self, meta: dict, path: Path):
        self.meta = meta
        self.path = path
        self.dt = float(meta["dt"])
        self.n_w = int(meta["n_w"])
        self.task = meta["task"]
        self.params = params_from_metadata(meta)

    def reset(self) -> None:
        pass

    def observe(self, p, v, reference) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def torque(self, action) -> np.ndarray:
        return np.asarray(action, dtype=float).reshape(-1)


# ----------------------------------------------------------------------------- MLP bundles
class _EnvObservation:
    """The env's observation of a task from ``(p, v, reference)`` (the task's own kernel)."""

    def __init__(self, meta: dict):
        from cmd_env.envs.registration import TASKS
        from cmd_env.envs.tasks import NO_INDEX

        ob = meta["observation"]
        task = meta["task"]
        if task not in TASKS:
            raise BundleError(f"bundle task {task!r} unknown; one of {sorted(TASKS)}")
        self.task_cls = TASKS[task]
        if task == "Trajectory":
            raise BundleError("Trajectory bundles are not supported on hardware (the reference is a "
                              "time-parametrised path, not a triple)")
        self._idx = NO_INDEX
        self.low = np.asarray(ob["low"], dtype=np.float32)
        self.high = np.asarray(ob["high"], dtype=np.float32)
        self.dim = len(ob["names"])
        self.k = len(self.task_cls.obs_spec)
        self.privileged = bool(ob.get("privileged", False))
        if self.dim != 5 + self.k + (9 if self.privileged else 0):
            raise BundleError(f"observation layout of {self.dim} entries does not match task {task} "
                              f"(5 sensor + {self.k} task{' + 9 privileged' if self.privileged else ''})")
        self._S = np.zeros((4, 1, 4))
        self._R = np.zeros((1, 3))
        self._tobs = np.zeros((1, self.k))
        self._err = np.zeros((1, 8))

    def __call__(self, p, v, reference) -> np.ndarray:
        S = self._S
        S[0, 0] = S[2, 0] = p
        S[1, 0] = S[3, 0] = v
        self._R[0] = reference
        self.task_cls.kernel(self._R, self._idx, S, self._tobs, self._err)
        row = np.empty(self.dim)
        row[0], row[1], row[2], row[3], row[4] = p[3], v[3], v[0], v[1], v[2]
        row[5 : 5 + self.k] = self._tobs[0]
        if self.privileged:
            o = 5 + self.k
            row[o : o + 9] = [p[0], p[1], math.sin(p[2]), math.cos(p[2]), p[3], v[0], v[1], v[2], v[3]]
        row = np.where(np.isnan(row), 0.0, row)
        return np.clip(row.astype(np.float32), self.low, self.high)


class MLPBundle(BundlePolicy):
    """The exported actor in numpy.

    Two paths give the same action (to float32 round-off; tests/agents/test_export.py):

    * a **single observation** (the robot's case, :meth:`predict` with an ``(obs_dim,)`` array)
      runs a precompiled float32 pass with preallocated buffers and no allocation but the
      returned copy: the VecNormalize affine map ``(x - mean) / std`` is folded into the first
      layer (its clip becomes a clip of the raw observation to ``mean +- clip_obs std``), each
      bias is the last row of an augmented weight matrix (the buffers end with a constant 1), so
      a layer is one ``np.dot(..., out=)`` and one in-place activation. Folding is skipped (the
      float64 path below serves) when some ``|mean_i| / std_i > FOLD_LIMIT``: the folded
      float32 sum would lose digits by cancellation.
    * a **batch** ``(n, obs_dim)`` (and the fallback) runs :meth:`forward` in float64 on the
      float32 weights, as the bundle stores them.
    """

    #: largest ``|mean_i| / std_i`` for which the normalisation is folded into the float32 first layer
    FOLD_LIMIT = 10.0

    def __init__(self, meta: dict, path: Path):
        super().__init__(meta, path)
        net = meta["network"]
        try:
            with np.load(path / net["weights"]) as z:
                self.layers = [(np.asarray(z[f"W{i}"], dtype=np.float64).T.copy(),
                                np.asarray(z[f"b{i}"], dtype=np.float64), a)
                               for i, a in enumerate(net["activations"])]
        except (OSError, KeyError, ValueError) as e:
            raise BundleError(f"{path / net['weights']}: {e}") from None
        for _, _, a in self.layers:
            if a not in ACTIVATIONS:
                raise BundleError(f"unsupported activation {a!r}; supported {ACTIVATIONS}")
        self.alpha = float(net.get("alpha", 0.01))
        norm = meta["observation"].get("normalization")
        self.norm = None
        if norm is not None:
            self.norm = (np.asarray(norm["mean"], float), np.sqrt(np.asarray(norm["var"], float) + norm["epsilon"]),
                         float(norm["clip_obs"]))
        act = meta["action"]
        self.squash = bool(act["squash"])
        self.low = np.asarray(act["low"], float)
        self.high = np.asarray(act["high"], float)
        self.tau_max = float(act["tau_max"])
        self.obs_dim = int(self.layers[0][0].shape[0])
        self._shape1 = (self.obs_dim,)
        self._obs = _EnvObservation(meta) if meta.get("task") else None
        self._single = self._compile()

    # -------------------------------------------------------------- the single-observation pass
    def _compile(self):
        """The single-observation pass (class docstring) as a closure over its buffers, or
        None when the normalisation cannot be folded (then :meth:`forward` serves)."""
        f32 = np.float32
        layers = [(WT.copy(), b.copy(), a) for WT, b, a in self.layers]
        clip_in = None
        if self.norm is not None:
            m, s, c = self.norm
            if np.max(np.abs(m) / s) > self.FOLD_LIMIT:
                return None
            WT0, b0, a0 = layers[0]
            layers[0] = (WT0 / s[:, None], b0 - (m / s) @ WT0, a0)  # float64 fold, then float32
            clip_in = ((m - c * s).astype(f32), (m + c * s).astype(f32))
        sizes = [self.obs_dim] + [WT.shape[1] for WT, _, _ in layers]
        bufs = [np.ones(n + 1, f32) for n in sizes[:-1]]  # trailing 1 multiplies the bias row
        out = np.empty(sizes[-1], f32)
        mats = [np.vstack([WT, b[None, :]]).astype(f32) for WT, b, _ in layers]
        steps = []  # (augmented input, matrix, output view, activation)
        for i, (A, (_, _, a)) in enumerate(zip(mats, layers)):
            dst = bufs[i + 1][:-1] if i + 1 < len(bufs) else out
            steps.append((bufs[i], A, dst, a))
        steps = tuple(steps)
        x_in = bufs[0][:-1]
        alpha = self.alpha
        dot, tanh, mn, mx, copyto = np.dot, np.tanh, np.minimum, np.maximum, np.copyto
        if self.squash:
            half = (0.5 * (self.high - self.low)).astype(f32)
            mid = (self.low + 0.5 * (self.high - self.low)).astype(f32)
        else:
            lo_a, hi_a = self.low.astype(f32), self.high.astype(f32)
        squash = self.squash

        def single(obs):
            if clip_in is None:
                copyto(x_in, obs, casting="unsafe")
            else:
                mn(obs, clip_in[1], out=x_in, casting="unsafe")
                mx(x_in, clip_in[0], out=x_in)
            for src, A, dst, a in steps:
                dot(src, A, out=dst)
                if a == "tanh":
                    tanh(dst, out=dst)
                elif a == "relu":
                    mx(dst, 0.0, out=dst)
                elif a != "identity":
                    dst[...] = _act(a, dst, alpha)
            if squash:
                tanh(out, out=out)
                np.multiply(out, half, out=out)
                np.add(out, mid, out=out)
            else:
                mn(out, hi_a, out=out)
                mx(out, lo_a, out=out)
            return out.copy()

        return single

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """The actor's action for ``obs`` (float64 on the float32 weights; any batch shape)."""
        x = np.array(obs, dtype=np.float64)
        if self.norm is not None:
            m, s, c = self.norm
            x -= m
            x /= s
            np.minimum(x, c, out=x)
            np.maximum(x, -c, out=x)
        for WT, b, a in self.layers:
            x = np.dot(x, WT)
            x += b
            if a == "tanh":
                np.tanh(x, out=x)
            elif a != "identity":
                x = _act(a, x, self.alpha)
        if self.squash:
            np.tanh(x, out=x)
            x += 1.0
            x *= 0.5 * (self.high - self.low)
            x += self.low
        else:
            np.minimum(x, self.high, out=x)
            np.maximum(x, self.low, out=x)
        return x

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if self._single is not None and type(observation) is np.ndarray and observation.shape == self._shape1:
            return self._single(observation), None
        obs = np.asarray(observation)
        if obs.shape[-1] != self.obs_dim or obs.ndim not in (1, 2):
            raise StateShapeError(f"observation must be ({self.obs_dim},) or (n, {self.obs_dim}); got {obs.shape}")
        return self.forward(obs).astype(np.float32), None

    def observe(self, p, v, reference):
        return self._obs(p, v, reference)

    def torque(self, action):
        return np.asarray(action, dtype=float).reshape(-1) * self.tau_max


class OnnxBundle(MLPBundle):
    """The same actor through onnxruntime (``policy.onnx``); observation and torque as MLPBundle."""

    def __init__(self, meta: dict, path: Path, threads: int = 1):
        super().__init__(meta, path)
        try:
            import onnxruntime as ort
        except ImportError:
            raise MissingDependencyError("onnxruntime", extra="export", purpose="running ONNX bundles") from None
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path / meta["network"]["onnx"]), so,
                                            providers=["CPUExecutionProvider"])
        self._in = self.session.get_inputs()[0].name

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        if obs.shape[-1] != self.obs_dim or obs.ndim not in (1, 2):
            raise StateShapeError(f"observation must be ({self.obs_dim},) or (n, {self.obs_dim}); got {obs.shape}")
        out = self.session.run(None, {self._in: obs.reshape(1, -1) if single else obs})[0]
        return (out[0] if single else out), None


# ----------------------------------------------------------------------------- controller bundles
CONTROLLER_FOR_TASK = {
    "backstepping": {"BodyVelocity": "body_velocity", "InertialVelocity": "inertial_velocity",
                     "Position": "position", "Balance": "position"},
    "lqr": {"BodyVelocity": "lqr", "Balance": "lqr"},
}


class ControllerBundle(BundlePolicy):
    """A model-based controller rebuilt from its exported configuration (numpy/scipy only)."""

    def __init__(self, meta: dict, path: Path):
        super().__init__(meta, path)
        from baselines import config as bc
        from baselines.policy import ControllerPolicy

        c = meta["controller"]
        name = c["name"]
        gains_cls = bc.GAINS[name]
        try:
            gains = gains_cls(**c["gains"])
        except (TypeError, ValueError) as e:
            raise BundleError(f"controller gains unusable: {e}") from None
        vg = bc.GAINS["inertial_velocity"](**c["velocity_gains"]) if name == "position" else None
        gdt = (vg if vg is not None else gains).dt
        if abs(gdt - self.dt) > 1e-12:
            raise BundleError(f"controller gains dt = {gdt} differs from the bundle dt = {self.dt}")
        par = self.params
        if name == "lqr":
            from baselines.lqr import LQRController

            ctrl = LQRController(par, gains, feedforward=c.get("feedforward", "nonlinear"))
            K = np.asarray(c["K"], float)
            if K.shape != ctrl.K.shape or not np.allclose(ctrl.K, K, rtol=1e-8, atol=1e-10):
                raise BundleError("the LQR gain recomputed on this side differs from the exported K "
                                  "(different python-control/scipy, or edited params)")
        else:
            from baselines import backstepping as bs

            if name == "body_velocity":
                ctrl = bs.BodyVelocityController(par, gains)
            elif name == "inertial_velocity":
                ctrl = bs.InertialVelocityController(par, gains)
            else:
                ctrl = bs.PositionController(par, gains, vg)
        self.controller = ctrl
        self.layout = meta["observation"].get("layout", "state")
        if self.layout == "env":  # the env's observation, decoded as the harness decodes it for the baselines
            from cmd_env.evaluation.entries import ObservationDecoder, _layout

            self._obs = _EnvObservation(meta)
            dec = ObservationDecoder(self.task, tuple(meta["observation"]["names"]))
            self.policy = ControllerPolicy(ctrl, obs_layout=_layout(c["kind"], self.task, dec), action="torque")
        elif self.layout == "state":  # bundles written before the env layout: [p, v, reference]
            self._obs = None
            self.policy = ControllerPolicy(ctrl, obs_layout="state", action="torque")
        else:
            raise BundleError(f"controller observation layout {self.layout!r}; expected 'env' or 'state'")

    def reset(self) -> None:
        self.policy.reset()

    def observe(self, p, v, reference):
        if self._obs is not None:
            return self._obs(p, v, reference)
        return np.concatenate([np.asarray(p, float), np.asarray(v, float), np.asarray(reference, float)])

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.policy.predict(observation, state, episode_start, deterministic)


def load_bundle(path, runtime: str = "numpy") -> BundlePolicy:
    """The runtime of the bundle at ``path``: ``runtime="numpy"`` (default) or ``"onnx"``
    (MLP bundles only)."""
    path = Path(path)
    meta = read_metadata(path)
    if runtime not in ("numpy", "onnx"):
        raise ParameterError("runtime", runtime, "'numpy' or 'onnx'")
    if meta["kind"] == "mlp":
        return OnnxBundle(meta, path) if runtime == "onnx" else MLPBundle(meta, path)
    if runtime == "onnx":
        raise ParameterError("runtime", runtime, "'numpy' for a controller bundle (no network to run)")
    return ControllerBundle(meta, path)
