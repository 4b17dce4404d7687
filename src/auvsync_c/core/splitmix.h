/* SplitMix64 (G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number generators",
 * OOPSLA 2014): the one portable random stream of the models, bit for bit the _splitmix of
 * src/auvsync_core/network.py.  Header only; no state outside the caller's variable. */
#ifndef AUVSYNC_SPLITMIX_H
#define AUVSYNC_SPLITMIX_H

#include <stdint.h>

/* One step: advances *state and returns the 64-bit output (_splitmix64). */
static inline uint64_t splitmix_next64(uint64_t *state) {
    uint64_t z;
    *state += UINT64_C(0x9E3779B97F4A7C15);
    z = *state;
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

/* One step: advances *state and returns a uniform double in [0, 1) (the top 53 bits of the output). */
static inline double splitmix_next(uint64_t *state) {
    return (double)(splitmix_next64(state) >> 11) * (1.0 / 9007199254740992.0);
}

#endif
