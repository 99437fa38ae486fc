"""Counter-based random streams, one per agent.

Each agent owns a 64-bit key drawn from a seeded ``numpy.random.Generator``; its n-th
uniform is a SplitMix64 hash of (key, n). Because a draw depends only on the agent's
key and counter, the vectorized runtime (all agents at once) and the reference runtime
(one agent at a time) see exactly the same numbers, so even stochastic HFAs agree tick
for tick, and an agent's stream does not depend on which group it is in.
"""

from __future__ import annotations

import numpy as np

_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB
_SCALE = 2.0**-53

#: Draws per agent per tick: one per hierarchy level (so depth must stay below this).
DRAWS_PER_TICK = 64


def agent_keys(seed: int | np.random.Generator | None, n: int) -> np.ndarray:
    """``n`` independent stream keys from a seed (or a Generator)."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return rng.integers(0, 2**64, size=n, dtype=np.uint64, endpoint=False)


def uniform(key: int, counter: int) -> float:
    """The ``counter``-th uniform in [0, 1) of stream ``key`` (the scalar path)."""
    z = (int(key) + (int(counter) + 1) * _GOLDEN) & _MASK
    z = ((z ^ (z >> 30)) * _M1) & _MASK
    z = ((z ^ (z >> 27)) * _M2) & _MASK
    z ^= z >> 31
    return (z >> 11) * _SCALE


def uniforms(keys: np.ndarray, counters: np.ndarray | int) -> np.ndarray:
    """Vectorized :func:`uniform`: the same numbers, bit for bit."""
    with np.errstate(over="ignore"):
        c = np.asarray(counters, dtype=np.uint64) + np.uint64(1)
        z = keys.astype(np.uint64, copy=False) + c * np.uint64(_GOLDEN)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
        z ^= z >> np.uint64(31)
    return (z >> np.uint64(11)).astype(np.float64) * _SCALE
