"""SplitMix64 (G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number
generators", OOPSLA 2014): the one portable random stream of the models.

Every random part of a model (the network's loss generators, the Gauss-Markov
current's noise) draws from it, so the C twin (``src/auvsync_c/core/splitmix.h``)
reproduces each draw bit for bit.  Python ints are unbounded: the state is kept
in 0 .. 2**64 - 1 by masking, which is ``uint64_t`` arithmetic in C.
"""

from __future__ import annotations

MASK = 0xFFFFFFFFFFFFFFFF


def splitmix64(state: int):
    """One step of SplitMix64: (new state, 64-bit output)."""
    state = (state + 0x9E3779B97F4A7C15) & MASK
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    z ^= z >> 31
    return state, z


def splitmix(state: int):
    """One step of SplitMix64: (new state, uniform in [0, 1) from the top 53 bits of the output)."""
    state, z = splitmix64(state)
    return state, (z >> 11) * (1.0 / 9007199254740992.0)
