"""Counter-based random numbers, vectorised over environments.

Every environment ``i`` owns a 64-bit key ``key[i]``; the ``j``-th number of draw number ``c``
of stream ``s`` is ``splitmix64(key[i], s, c, j)``. Because a number depends only on
``(key, stream, counter, index)``, N environments draw in one numpy call and the batched env
reproduces N independent single envs bit for bit (the single env is the ``N = 1`` case of the
same code). The keys themselves come from Gymnasium's seeding (``np_random(seed)``), so
``reset(seed=s)`` of a single env and ``reset(seed=s)`` of a vector env (env ``i`` seeded with
``s + i``, Gymnasium's convention) give the same numbers.

splitmix64 is the finaliser of Steele, Lea & Flood (2014), "Fast splittable pseudorandom number
generators"; it passes BigCrush as a counter-based generator.
"""

from __future__ import annotations

import contextlib

import numpy as np

from cmd_env.model import _fast
from cmd_env.model._fast import jit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53

# stream identifiers (any distinct constants)
STREAM_RESET = 1
STREAM_PARAMS = 2
STREAM_REFERENCE = 3
STREAM_PUSH = 4
STREAM_BIAS = 5
STREAM_NOISE = 6
STREAM_EPISODE = 7


@jit
def _mix1(z):
    """The splitmix64 finaliser of one uint64 (wrapping arithmetic)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit
def _derive1(z, salt):
    return _mix1(z + np.uint64(salt) * _GOLDEN + _GOLDEN)


@jit
def _mix_all(z, out):
    for j in range(z.shape[0]):
        out[j] = _mix1(z[j])


@jit
def _uniform_all(key, stream, ctr, n, out):
    for j in range(key.shape[0]):
        base = _derive1(key[j], stream)
        for i in range(n):
            idx = ctr[j] * np.uint64(n) + np.uint64(i)
            z = _mix1(base + (idx + np.uint64(1)) * _GOLDEN)
            out[j, i] = np.float64(z >> _S11) * _INV53


def _quiet():
    # the interpreted fallback does the wrapping uint64 arithmetic on numpy scalars, which warn
    return contextlib.nullcontext() if _fast.AVAILABLE else np.errstate(over="ignore")


def mix(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser, elementwise on a uint64 array (wrapping arithmetic)."""
    z = np.ascontiguousarray(z, dtype=np.uint64)
    out = np.empty(z.shape, dtype=np.uint64)
    with _quiet():
        _mix_all(z.reshape(-1), out.reshape(-1))
    return out


def derive(key: np.ndarray, *salts: int) -> np.ndarray:
    """A new key per environment from ``key`` and integer salts."""
    z = np.asarray(key, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for s in salts:
            z = mix(z + np.uint64(s) * _GOLDEN + _GOLDEN)
    return z


def uniform(key: np.ndarray, stream: int, counter, n: int) -> np.ndarray:
    """``(N, n)`` uniforms in [0, 1) for keys ``key`` (N,), draw number ``counter`` (N,) or int:
    number ``i`` of draw ``c`` is ``mix(derive(key, stream) + (c n + i + 1) golden) >> 11``
    times 2^-53."""
    key = np.ascontiguousarray(key, dtype=np.uint64)
    ctr = np.ascontiguousarray(np.broadcast_to(np.asarray(counter, dtype=np.uint64), key.shape))
    out = np.empty((key.shape[0], n))
    with _quiet():
        _uniform_all(key, stream, ctr, n, out)
    return out


def normal(key: np.ndarray, stream: int, counter, n: int) -> np.ndarray:
    """``(N, n)`` standard normals (Box--Muller on counter-based uniforms)."""
    m = (n + 1) // 2
    u = uniform(key, stream, counter, 2 * m)
    u1 = 1.0 - u[:, :m]  # in (0, 1], log is finite
    u2 = u[:, m:]
    r = np.sqrt(-2.0 * np.log(u1))
    z = np.concatenate([r * np.cos(2 * np.pi * u2), r * np.sin(2 * np.pi * u2)], axis=1)
    return z[:, :n]


def key_from_generator(gen: np.random.Generator) -> int:
    """A 63-bit key drawn from a Gymnasium ``np_random`` generator (one draw)."""
    return int(gen.integers(0, 2**63 - 1, dtype=np.int64))


def key_from_seed(seed: int | None) -> int:
    """The key a single env gets from ``reset(seed=seed)`` (Gymnasium's ``np_random(seed)``)."""
    from gymnasium.utils import seeding

    gen, _ = seeding.np_random(seed)
    return key_from_generator(gen)
