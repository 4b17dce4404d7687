"""The models' mathematics: plain functions and frozen dataclasses, no FMI import.

:data:`SEED_MAX` bounds every seed of a random part of a model (the
network's loss generators, the Gauss-Markov current): the FMUs hold a seed
in an FMI 2 ``Integer``, a 32-bit signed integer, so a seed is one of
0 .. 2**31 - 1.
"""

#: the largest seed an FMU can hold (FMI 2 Integer: 32-bit signed)
SEED_MAX = 2**31 - 1
