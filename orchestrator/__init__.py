"""auvsync's orchestrator: scenarios, the FMUs, the co-simulation, the reference engine, results, campaigns.

The packages, each importing only those below it (``make house`` checks it;
docs/architecture.md draws it):

* :mod:`orchestrator.common`: atomic writes, temporary folders, signals, the errors of a run;
* :mod:`orchestrator.scenario`: scenario files validated into typed objects, the built-ins, preflight;
* :mod:`orchestrator.fmus`: build, validate, safe extraction, the wired system, SSP/OSP export;
* :mod:`orchestrator.results`: the stores of a run's rows and its summary;
* :mod:`orchestrator.cosim` and :mod:`orchestrator.reference`: the two engines;
* :mod:`orchestrator.run` (one run, either engine) and :mod:`orchestrator.results.figures`;
* :mod:`orchestrator.campaign` and :mod:`orchestrator.cli`: they see everything.

May import: nothing of its own packages (``PROJECT_VERSION`` comes from ``fmu_support``).
"""

from fmu_support.metadata import VERSION as PROJECT_VERSION

__all__ = ["PROJECT_VERSION"]
