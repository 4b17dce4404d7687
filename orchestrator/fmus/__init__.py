"""The FMUs: build, validate, safe extraction, the wired system of a scenario, SSP/OSP export.

* :mod:`.build`: the FMUs built with pythonfmu from ``src/`` (and the loader shim), their
  model descriptions finished, checks that a built FMU is current;
* :mod:`.interpreter`, :mod:`.user_python`: the Python the loader shim starts in a non-Python host:
  what a build records in an FMU (by default nothing), and the user's file it writes instead;
* :mod:`.validate`, :mod:`.archive`: checks of an FMU file and its safe extraction;
* :mod:`.system`, :mod:`.sea`: a scenario as FMU instances, parameters and connections;
* :mod:`.wiring`: a wired system's checks and the dependency order of its connections (our
  master's, :mod:`auvsync_orchestrator.cosim`, and the container FMU's, :mod:`.container`);
* :mod:`.export`: that system as an SSP or OSP file for other tools;
* :mod:`.container`, :mod:`.container_md`: that system as one container FMU and its model description;
* :mod:`.doctor`, :mod:`.contents`, :mod:`.shim_order`: what a machine needs to run the FMUs in another
  tool (nested FMUs of any container, what each binary is, the loader shim's choice of Python).

May import: :mod:`auvsync_orchestrator` (its version), :mod:`auvsync_orchestrator.common`,
:mod:`auvsync_orchestrator.scenario`; the FMUs' own sources (:mod:`auvsync_core`, :mod:`auvsync_fmu_support`,
:mod:`auvsync_controller_fmu`, :mod:`auvsync_sync_fmu`) and fmpy.  Never results, the co-simulation, the CLI
or campaigns.
"""
