"""Input checks for array arguments: clear, typed errors instead of NaNs or broadcasting bugs."""

from __future__ import annotations

import math

import numpy as np

from cmd_env.errors import StateShapeError

_F64 = np.dtype(np.float64)


def check_last_dim(x, n: int, name: str, finite: bool = False) -> np.ndarray:
    """Return ``x`` as a float array whose last axis has length ``n``; raise otherwise."""
    if type(x) is np.ndarray and x.dtype == _F64 and x.ndim and x.shape[-1] == n:
        if not finite:
            return x  # fast path (hot loops)
        if x.ndim == 1 and n <= 16 and all(map(math.isfinite, x.tolist())):
            return x  # (a short state vector: cheaper than np.isfinite + np.all)
    arr = np.asarray(x)
    if not np.iscomplexobj(arr):  # complex inputs are kept (complex-step differentiation)
        arr = arr.astype(float, copy=False)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise StateShapeError(
            f"{name} must have shape (..., {n}); got shape {arr.shape}"
        )
    if finite and not np.all(np.isfinite(arr)):
        raise StateShapeError(f"{name} contains NaN or inf")
    return arr
