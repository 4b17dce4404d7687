"""auvsync from Python: run scenarios, change them in code, load runs, run campaigns.

>>> import auvsync
>>> r = auvsync.run("circle", stop_time=5)       # a built-in scenario, 5 s of simulated time
>>> r.results["auv1.x"]                          # a pandas DataFrame indexed by time [s]
>>> r.summary["final"]                           # summary.json
>>> r.plot()                                     # the figures, into r.out
>>> s = auvsync.load_scenario("case1_acoustic").replace({"network.slot": 4.0})
>>> auvsync.run(s, stop_time=60).summary["final"]["sync_error_abs_max"]

Every name is :mod:`orchestrator.api`'s, or an error type of the orchestrator (this package holds no code of its own).

May import: :mod:`orchestrator.api`, the error types and the version of :mod:`orchestrator` (floor 7, above the command line, ``make house``).
"""

from orchestrator import PROJECT_VERSION as __version__
from orchestrator.api.campaigns import Campaign, campaign
from orchestrator.api.options import RunOptionError, cache_dir, default_fmu_dir
from orchestrator.api.runs import NotARunError, Run, load, run
from orchestrator.api.scenarios import Scenario, load_scenario
from orchestrator.campaign.spec import CampaignError
from orchestrator.common.errors import CoSimulationError, RunInterrupted
from orchestrator.fmus.build import BuildError
from orchestrator.scenario import ScenarioError, builtin_names

__all__ = [
    "BuildError",
    "Campaign",
    "CampaignError",
    "CoSimulationError",
    "NotARunError",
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
]
