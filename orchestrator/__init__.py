"""auvsync's orchestrator: scenarios, the FMUs, the co-simulation, the reference engine, results, campaigns.

The packages, each importing only those below it (``make house`` checks it;
docs/architecture.md draws it):

* :mod:`auvsync_orchestrator.common`: atomic writes, temporary folders, signals, the errors of a run;
* :mod:`auvsync_orchestrator.scenario`: scenario files validated into typed objects, the built-ins, preflight;
* :mod:`auvsync_orchestrator.fmus`: build, validate, safe extraction, the wired system, SSP/OSP export;
* :mod:`auvsync_orchestrator.results`: the stores of a run's rows and its summary;
* :mod:`auvsync_orchestrator.cosim` and :mod:`auvsync_orchestrator.reference`: the two engines;
* :mod:`auvsync_orchestrator.run` (one run, either engine) and :mod:`auvsync_orchestrator.results.figures`;
* :mod:`auvsync_orchestrator.campaign` and :mod:`auvsync_orchestrator.cli`: they see everything.

May import: nothing of its own packages (``PROJECT_VERSION`` comes from ``auvsync_fmu_support``).
"""

from auvsync_fmu_support.metadata import VERSION as PROJECT_VERSION

__all__ = ["PROJECT_VERSION"]
