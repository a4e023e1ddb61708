"""Counter-based random numbers, vectorised over environments.

Every environment ``i`` owns a 64-bit key ``key[i]``; the ``j``-th number of draw number ``c``
of stream ``s`` is ``splitmix64(key[i], s, c, j)``. Because a number depends only on
``(key, stream, counter, index)``, N environments draw in one compiled call and the batched env
reproduces N independent single envs bit for bit (the single env is the ``N = 1`` case of the
same code). The keys themselves come from Gymnasium's seeding (``np_random(seed)``), so
``reset(seed=s)`` of a single env and ``reset(seed=s)`` of a vector env (env ``i`` seeded with
``s + i``, Gymnasium's convention) give the same numbers.

splitmix64 is the finaliser of Steele, Lea & Flood (2014), "Fast splittable pseudorandom number
generators"; it passes BigCrush as a counter-based generator.
"""

from __future__ import annotations

import functools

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


def _u64_jit(f):
    """:func:`jit`; interpreted (no numba), ``f`` runs under ``np.errstate(over="ignore")``: the
    wrapping uint64 arithmetic on numpy scalars would warn there."""
    if _fast.AVAILABLE:
        return jit(f)

    @functools.wraps(f)
    def quiet(*args):
        with np.errstate(over="ignore"):
            return f(*args)

    return quiet


@_u64_jit
def _mix1(z):
    """The splitmix64 finaliser of one uint64 (wrapping arithmetic)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@_u64_jit
def _derive1(z, salt):
    return _mix1(z + np.uint64(salt) * _GOLDEN + _GOLDEN)


@_u64_jit
def uniform1(key, stream, ctr, n, i):
    """Number ``i`` of draw ``ctr`` (``n`` numbers a draw) of stream ``stream`` for one ``key``
    (all uint64-compatible): ``mix(derive(key, stream) + (ctr n + i + 1) golden) >> 11``
    times 2^-53, in [0, 1)."""
    base = _derive1(np.uint64(key), stream)
    idx = np.uint64(ctr) * np.uint64(n) + np.uint64(i)
    z = _mix1(base + (idx + np.uint64(1)) * _GOLDEN)
    return np.float64(z >> _S11) * _INV53


@_u64_jit
def _mix_all(z, out):
    for j in range(z.shape[0]):
        out[j] = _mix1(z[j])


@_u64_jit
def _derive_all(z, salts, out):
    for j in range(z.shape[0]):
        y = z[j]
        for s in salts:
            y = _derive1(y, s)
        out[j] = y


@_u64_jit
def episode_key1(base, episode):
    """Key of episode ``episode`` (>= 0) of an env whose seed gave key ``base``."""
    return _derive1(np.uint64(base) ^ _mix1(np.uint64(episode) + np.uint64(1)), STREAM_EPISODE)


@_u64_jit
def _episode_keys(base, episode, out):
    for j in range(base.shape[0]):
        out[j] = episode_key1(base[j], episode[j])


@_u64_jit
def _uniform_all(key, stream, ctr, ctr0, n, out):
    for j in range(key.shape[0]):
        # (both branches uint64: numba would unify a uint64 with an int64 as float64)
        c = np.uint64(ctr[j]) if ctr.shape[0] > 0 else np.uint64(ctr0)
        for i in range(n):
            out[j, i] = uniform1(key[j], stream, c, n, i)


def _u64(x):
    return np.ascontiguousarray(x, dtype=np.uint64).reshape(-1)


def mix(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser, elementwise on a uint64 array (wrapping arithmetic)."""
    shape = np.shape(z)
    z = _u64(z)
    out = np.empty_like(z)
    _mix_all(z, out)
    return out.reshape(shape)[()]  # (a numpy scalar for a scalar)


def derive(key: np.ndarray, *salts: int) -> np.ndarray:
    """A new key per environment from ``key`` and integer salts: ``z = mix(z + (s + 1) golden)``
    for each salt ``s`` in turn."""
    z = _u64(key)
    out = np.empty_like(z)
    _derive_all(z, np.array(salts, dtype=np.uint64), out)
    return out.reshape(np.shape(key))[()]


def episode_keys(base: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """Key of episode ``episode`` of envs whose seeds gave ``base`` (vectorised
    :func:`episode_key1`)."""
    base = _u64(base)
    out = np.empty_like(base)
    _episode_keys(base, _u64(episode), out)
    return out


def uniform(key: np.ndarray, stream: int, counter, n: int) -> np.ndarray:
    """``(N, n)`` uniforms in [0, 1) for keys ``key`` (N,), draw number ``counter`` (N,) or int
    (:func:`uniform1`)."""
    key = _u64(key)
    out = np.empty((key.shape[0], n))
    if isinstance(counter, (int, np.integer)):
        _uniform_all(key, stream, _NO_CTR, np.uint64(counter), n, out)
    else:
        ctr = _u64(np.broadcast_to(counter, key.shape))
        _uniform_all(key, stream, ctr, 0, n, out)
    return out


_NO_CTR = np.zeros(0, dtype=np.uint64)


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
