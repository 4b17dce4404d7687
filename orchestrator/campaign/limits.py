"""The bounds of what a campaign spec can ask for (imports nothing: the CLI's parser reads them at start-up).

Each is refused with the entry named before anything is planned (:mod:`.spec`): the runs of a campaign (its design
points x repetitions; ``--max-runs`` raises :data:`MAX_RUNS` up to :data:`MAX_RUNS_CEILING`, past which the plan
alone, a record per run, no longer fits in memory), a run's wall-clock and memory limits (a week; 1 TiB, what
setrlimit is given), the seed (numpy's SeedSequence takes any integer, a record keeps 64 bits).
"""

MAX_RUNS = 10_000
MAX_RUNS_CEILING = 10_000_000
MAX_TIMEOUT_S = 7 * 24 * 3600.0
MAX_MEMORY_MB = 1 << 20
MAX_SEED = (1 << 64) - 1
