"""auvsync from Python: run scenarios, change them in code, load runs, run campaigns.

```python
import auvsync

r = auvsync.run("circle", stop_time=5)      # a built-in scenario, 5 s of simulated time
r.results["auv1.x"]                         # a pandas DataFrame indexed by time [s]
r.summary["final"]                          # summary.json, as a dict
r.plot()                                    # the figures of `auvsync run --plot`, into r.out

s = auvsync.load_scenario("case1_acoustic").replace({"network.slot": 8.0})
auvsync.run(s, stop_time=60).summary["final"]["sync_error_abs_max"]
auvsync.load("runs/circle-20260101-120000")  # a folder a run (API or CLI) wrote
```

Where things go:

* **Results.** [`run`][auvsync.run] writes into ``out``; without it, into a new folder
  ``runs/<scenario>-<YYYYmmdd-HHMMSS>`` below the current folder (never an earlier run's: a
  script runs many; ``auvsync run`` writes into ``out/``, the same folder each time).
  `Run.out` says where. The folder holds what ``auvsync run --out`` writes
  (``results.parquet/`` or ``results.csv``, ``summary.json``, ``network_events.csv``, figures,
  ``scenario.json``: the scenario that ran, changes made in code included) and ``manifest.json``,
  the names of those files: the next run into the folder removes them, and nothing else.
* **FMUs.** A co-simulation needs the three FMUs. They are looked for, and built on first use
  when missing or stale (a few seconds each), in [`default_fmu_dir`][auvsync.default_fmu_dir]: the folder named by
  ``AUVSYNC_FMU_DIR``, else the ``fmus/`` of a source checkout (where ``make fmus`` builds
  them), else ``fmus/`` in the user's cache folder (``~/.cache/auvsync/fmus``:
  [`cache_dir`][auvsync.cache_dir]). ``fmus=`` chooses another folder.
* **Errors.** Nothing prints; every problem is an exception whose message names what is
  wrong: [`ScenarioError`][auvsync.ScenarioError] (an unknown scenario, an invalid field, in [`Scenario.replace`][auvsync.Scenario.replace]
  too), [`RunOptionError`][auvsync.RunOptionError] (a bad or refused option), [`BuildError`][auvsync.BuildError],
  [`CoSimulationError`][auvsync.CoSimulationError] and [`RunInterrupted`][auvsync.RunInterrupted] (the run stopped: the rows so far and
  ``summary.json`` are written, [`load`][auvsync.load] reads them), [`ProgressCallbackError`][auvsync.ProgressCallbackError]
  (your progress callback raised; the run is complete), [`NotARunError`][auvsync.NotARunError],
  [`CampaignError`][auvsync.CampaignError].

Every name is `auvsync_orchestrator.api`'s, or an error type of the orchestrator (this package
holds no code of its own).

May import: `auvsync_orchestrator.api`, the error types and the version of `auvsync_orchestrator`
(floor 7, above the command line, ``make house``).
"""

from auvsync_orchestrator import PROJECT_VERSION as __version__
from auvsync_orchestrator.api.callbacks import ProgressCallbackError
from auvsync_orchestrator.api.campaigns import Campaign, campaign, tune
from auvsync_orchestrator.api.options import RunOptionError, cache_dir, default_fmu_dir
from auvsync_orchestrator.api.runs import NotARunError, Run, load, run
from auvsync_orchestrator.api.scenarios import Scenario, load_scenario
from auvsync_orchestrator.campaign.spec import CampaignError
from auvsync_orchestrator.common.errors import CoSimulationError, RunInterrupted
from auvsync_orchestrator.fmus.build import BuildError
from auvsync_orchestrator.scenario import ScenarioError, builtin_names

__all__ = [
    "BuildError",
    "Campaign",
    "CampaignError",
    "CoSimulationError",
    "NotARunError",
    "ProgressCallbackError",
    "Run",
    "RunInterrupted",
    "RunOptionError",
    "Scenario",
    "ScenarioError",
    "__version__",
    "builtin_names",
    "cache_dir",
    "campaign",
    "default_fmu_dir",
    "load",
    "load_scenario",
    "run",
    "tune",
]
