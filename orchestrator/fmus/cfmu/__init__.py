"""The C twin of the FMUs: generated headers and model descriptions, compilation, the FMU archives.

``auvsync build --impl c`` builds the vehicle, the controller and the sync
block a second time, in C99 (``src/auvsync_c``), as FMI 2.0 and FMI 3.0
co-simulation FMUs that need nothing from their host (no Python):

* :mod:`.description`: the C FMU's model description, written by the code
  that finishes the Python FMU's (the same variables, value references,
  units, bounds, dependencies), with the C FMU's own token and capabilities;
* :mod:`.header`: the model's ``variables.h`` generated from the same
  declarations and that description (struct, value references, starts,
  bounds, the variable table of the shared FMI layer);
* :mod:`.compile`: the compilers of each platform and their flags;
* :mod:`.package`: the FMU archive (binaries, ``sources/``, build description).

May import: what :mod:`auvsync_orchestrator.fmus` may import, and its :mod:`.build`
and :mod:`.fmi3` (the Python FMUs' staging and description writers).
"""
