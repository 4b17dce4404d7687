"""The FMUs: build, validate, safe extraction, the wired system of a scenario, SSP/OSP export.

* :mod:`.build`: the three FMUs built with pythonfmu from ``src/`` (and the loader shim);
* :mod:`.validate`, :mod:`.archive`: checks of an FMU file and its safe extraction;
* :mod:`.system`, :mod:`.sea`: a scenario as FMU instances, parameters and connections;
* :mod:`.export`: that system as an SSP or OSP file for other tools.

May import: :mod:`orchestrator.common`, :mod:`orchestrator.scenario`.
"""
