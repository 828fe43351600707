"""A tiny deterministic random number generator usable inside compiled (numba) code.

The generator is splitmix64 (Steele, Lea and Flood 2014; the seeding generator of
``xoshiro``/``java.util.SplittableRandom``). Its state is a single ``uint64``; step ``k`` of a
stream started at ``s`` is a pure function of ``s + k * GOLDEN``:

.. math::

    s_{k} = s_0 + k\\,\\gamma \\pmod{2^{64}}, \\qquad z_k = \\mathrm{mix64}(s_k)

with the Weyl increment :math:`\\gamma` = ``0x9E3779B97F4A7C15``. Nothing is shared between
streams or threads, so a parallel batch runner, a compiled simulation kernel and a real-time loop
that draw from the same ``(seed, stream)`` see the same numbers regardless of scheduling.

Two ways to draw:

* **stateful**: the state is a 1-element ``np.uint64`` array advanced in place
  (:func:`rng_next_u64`, :func:`rng_uniform`, :func:`rng_normal`), created by :func:`seed_state`;
* **counter-based**: :func:`rng_uniform_at` / :func:`rng_normal_at` take a ``key`` and a
  ``counter`` (e.g. the integration step) and need no state at all.

Independent streams (one per sensor, one per Monte-Carlo run) come from one user seed through
:func:`seed_state` ``(seed, stream)``: the starting state is ``mix64(mix64(seed) ^ mix64(stream
+ salt))``, a pseudo-random point of the 2^64 cycle, so two streams overlap only after about
2^64 / (number of streams) draws.

The generator is for simulated measurement noise, not for cryptography.

References
----------
G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number generators",
OOPSLA 2014.
"""

from __future__ import annotations

import math
import operator

import numpy as np

from ehss.core.jit import njit
from ehss.errors import ParameterError

__all__ = [
    "GOLDEN",
    "mix64",
    "rng_next_u64",
    "rng_normal",
    "rng_normal_at",
    "rng_uniform",
    "rng_uniform_at",
    "seed_state",
    "seed_state_jit",
]

# Constants are module-level numpy scalars: numba freezes them into the compiled code.
GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # Weyl increment gamma (odd, 2^64 / golden ratio)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_STREAM_SALT = np.uint64(0xD1B54A32D192ED03)  # separates the stream index from the seed
_INV_2_53 = 1.0 / 9007199254740992.0  # 2^-53
_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def mix64(z):
    """splitmix64 output function (a bijection of uint64); all arithmetic modulo 2^64."""
    z = np.uint64(z)
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True)
def rng_next_u64(state):
    """Advance ``state`` (1-element uint64 array) by one step and return the next uint64."""
    s = state[0] + GOLDEN
    state[0] = s
    return mix64(s)


@njit(cache=True, inline="always")
def _u64_to_unit(z):
    """Top 53 bits of z as a float in [0, 1)."""
    return np.float64(z >> _S11) * _INV_2_53


@njit(cache=True)
def rng_uniform(state):
    """Next uniform float in [0, 1) (53-bit resolution); advances ``state`` by one step."""
    return _u64_to_unit(rng_next_u64(state))


@njit(cache=True, inline="always")
def _box_muller(a, b):
    """Standard normal from two uniforms a, b in [0, 1); the second Box-Muller value is dropped."""
    u1 = 1.0 - a  # in (0, 1]: log is finite
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * b)


@njit(cache=True)
def rng_normal(state):
    """Next standard normal N(0, 1) by Box-Muller; advances ``state`` by two steps."""
    a = rng_uniform(state)
    b = rng_uniform(state)
    return _box_muller(a, b)


@njit(cache=True)
def rng_uniform_at(key, counter):
    """Counter-based uniform in [0, 1): a pure function of (key, counter), no state.

    ``key`` is a uint64 (e.g. ``seed_state(seed, stream)[0]``), ``counter`` a non-negative
    integer (e.g. the sample index). Equals the ``counter+1``-th draw of :func:`rng_uniform`
    from a state initialised to ``key``.
    """
    s = np.uint64(key) + (np.uint64(counter) + _ONE) * GOLDEN
    return _u64_to_unit(mix64(s))


@njit(cache=True)
def rng_normal_at(key, counter):
    """Counter-based standard normal: a pure function of (key, counter), no state.

    Uses the uniforms at counters ``2*counter`` and ``2*counter + 1``, so it equals the
    ``counter+1``-th draw of :func:`rng_normal` from a state initialised to ``key``.
    """
    c = np.uint64(counter) * np.uint64(2)
    a = rng_uniform_at(key, c)
    b = rng_uniform_at(key, c + _ONE)
    return _box_muller(a, b)


@njit(cache=True)
def seed_state_jit(seed, stream):
    """Compiled twin of :func:`seed_state` (no validation): uint64 seed and stream -> state."""
    out = np.empty(1, dtype=np.uint64)
    out[0] = mix64(mix64(np.uint64(seed)) ^ mix64(np.uint64(stream) + _STREAM_SALT))
    return out


def _as_u64(name: str, value) -> np.uint64:
    try:
        v = operator.index(value)
    except TypeError:
        raise ParameterError(
            f"{name} must be an integer, got {value!r}; pass e.g. {name}=0", field=name, value=value
        ) from None
    if not 0 <= v < 2**64:
        raise ParameterError(
            f"{name} must be in [0, 2**64), got {value!r}; use a non-negative integer",
            field=name,
            value=value,
        )
    return np.uint64(v)


def seed_state(seed: int, stream: int = 0) -> np.ndarray:
    """Starting state (1-element uint64 array) of stream ``stream`` derived from ``seed``.

    Parameters
    ----------
    seed : int
        User seed, 0 <= seed < 2^64.
    stream : int
        Stream index, 0 <= stream < 2^64 (e.g. 0: displacement sensor, 1: p1 sensor, ...).

    Returns
    -------
    numpy.ndarray
        Shape (1,), dtype uint64, to be advanced in place by :func:`rng_uniform` and
        :func:`rng_normal`; ``state[0]`` is also a valid ``key`` for the counter-based draws.
    """
    return seed_state_jit(_as_u64("seed", seed), _as_u64("stream", stream))
