"""The one ``Policy`` protocol, and the adapter that puts a model-based controller behind it.

``Policy`` has SB3's ``PolicyPredictor`` shape (``stable_baselines3.common.type_aliases``), so
SB3's ``evaluate_policy`` and rl-zoo3 tooling accept baselines unchanged::

    predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)
    reset() -> None

Model-based controllers additionally expose ``control(state, reference, t) -> tau`` (see
:mod:`baselines.backstepping`, :mod:`baselines.lqr`); :class:`ControllerPolicy` adapts them:

* observation layout (required; there is no default, so an env observation is never misread
  as a state): ``obs_layout="state"`` reads a raw state array ``obs[..., 0:8] = [x, y, phi,
  theta_p, v_x, v_y, phi_dot, theta_p_dot]`` and, if present, ``obs[..., 8:11]`` the
  controller's reference -- no env produces that layout; a callable ``obs_layout(obs_row) ->
  (state8, reference or None)`` maps any other observation. For a cmd_env environment use
  :func:`cmd_env.evaluation.baseline_policy`, which decodes the env's own observation by name.
  Without a reference in the observation, the ``reference`` given here, else the controller's
  own, is used.
* action: ``"torque"`` returns ``tau`` [N m]; ``"normalized"`` returns ``tau / tau_scale``
  (``tau_scale`` default ``params.tau_max``: the env's ``action_mode="torque"`` scaling; pass
  the env's torque limit). Nothing is clipped here: a normalised action outside [-1, 1] means
  the controller asked for more than the limit.
* batched observations ``(n_envs, obs_dim)`` get one controller copy per env (the controllers
  keep internal states); ``episode_start[i]`` resets copy ``i``. The hidden ``state`` argument
  of SB3 is unused (the internal states live in the controller copies) and returned as None.
* each ``predict`` advances the controller's internal states by its control period ``dt``:
  call it once per control step of an environment whose period equals ``dt``.
"""

from __future__ import annotations

import copy
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from cmd_env.errors import ParameterError, StateShapeError


@runtime_checkable
class Policy(Protocol):
    """SB3-compatible policy: ``predict`` and ``reset``."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]: ...

    def reset(self) -> None: ...


class ControllerPolicy:
    """A model-based controller (``control(state, reference, t) -> tau``) as a :class:`Policy`."""

    def __init__(self, controller, reference=None, obs_layout: str | Callable | None = None,
                 action: str = "torque", tau_scale: float | None = None):
        if action not in ("torque", "normalized"):
            raise ParameterError("action", action, "'torque' or 'normalized'")
        if obs_layout is None:
            raise ParameterError("obs_layout", None, "'state' (a raw [p, v] array) or a callable obs -> (state8, "
                                 "reference)", "for a cmd_env env use cmd_env.evaluation.baseline_policy(env, kind)")
        if not (obs_layout == "state" or callable(obs_layout)):
            raise ParameterError("obs_layout", obs_layout, "'state' or a callable obs -> (state8, reference)")
        self.controller = controller
        self.reference = None if reference is None else tuple(float(a) for a in reference)
        self.obs_layout = obs_layout
        self.action = action
        self.tau_max = float(controller.params.tau_max if tau_scale is None else tau_scale)
        if not (self.tau_max > 0 and np.isfinite(self.tau_max)):
            raise ParameterError("tau_scale", tau_scale, "(0, inf) N m")
        self._prototype = copy.deepcopy(controller)
        self._copies: list = [controller]
        self._t: list[float] = [0.0]
        self._fresh: list[bool] = [True]

    @property
    def dt(self) -> float:
        return self.controller.dt

    def reset(self) -> None:
        """Forget the internal states of every copy; the next ``predict`` re-initialises."""
        for i in range(len(self._copies)):
            self._fresh[i] = True
            self._t[i] = 0.0

    def _split(self, row):
        if callable(self.obs_layout):
            state, ref = self.obs_layout(row)
        else:
            if row.shape[-1] < 8:
                raise StateShapeError(
                    f"observation has {row.shape[-1]} entries; obs_layout='state' needs >= 8 "
                    "([p, v], then optionally the 3 reference values)"
                )
            state = row[:8]
            ref = row[8:11] if row.shape[-1] >= 11 else None
        if ref is None:
            ref = self.reference
        if ref is None:
            ref = getattr(self.controller, "reference", None)
        if ref is None:
            raise ParameterError("reference", None, "in obs[8:11], given to ControllerPolicy, or set on the controller")
        return np.asarray(state, dtype=float), ref

    def _ensure(self, n):
        while len(self._copies) < n:
            self._copies.append(copy.deepcopy(self._prototype))
            self._t.append(0.0)
            self._fresh.append(True)

    def _act(self, i, row):
        state, ref = self._split(row)
        ctrl = self._copies[i]
        if self._fresh[i]:
            if hasattr(ctrl, "set_reference"):
                ctrl.set_reference(ref)
            ctrl.reset(state)
            self._fresh[i] = False
            self._t[i] = 0.0
        tau = np.asarray(ctrl.control(state, ref, self._t[i]), dtype=float)
        self._t[i] += ctrl.dt
        return tau / self.tau_max if self.action == "normalized" else tau

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=float)
        if obs.ndim == 1:
            if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
                self._fresh[0] = True
            return self._act(0, obs), None
        if obs.ndim != 2:
            raise StateShapeError(f"observation must be (obs_dim,) or (n_envs, obs_dim); got {obs.shape}")
        n = obs.shape[0]
        self._ensure(n)
        if episode_start is not None:
            es = np.asarray(episode_start, dtype=bool).reshape(-1)
            for i in np.nonzero(es)[0]:
                self._fresh[int(i)] = True
        return np.stack([self._act(i, obs[i]) for i in range(n)]), None
