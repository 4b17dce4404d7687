"""What a run leaves: the stores of its rows and its summary (its figures: :mod:`.figures`).

* :mod:`.store`: rows streamed to Parquet or CSV and read back (:func:`load_results`,
  :class:`RunView`); the master's sinks (:class:`ResultWriter`, :class:`MemorySink`,
  :class:`Tee`) and in-memory :class:`Results`;
* :mod:`.summary`: ``summary.json``: final values, synchronisation, formation phases,
  preflight findings; with :mod:`.network` (synchronisation metrics, the network block,
  consensus bounds, the packet event log), :mod:`.sea` (the current and the actuators)
  and :mod:`.separation` (distances, the closest approach, safety warnings);
* :mod:`.folder`: the run's folder: ``manifest.json`` of the files a run wrote, the rule that a
  run removes only those and refuses a foreign file, the scenario the run kept (``scenario.json``);
* :mod:`.figures`: the figures of ``--plot`` (rank 5: it imports this package, never
  the other way round).

May import: :mod:`auvsync_orchestrator.common`, :mod:`auvsync_orchestrator.scenario`, :mod:`auvsync_orchestrator.fmus`
(the synchronisation FMU's instance name) and :mod:`auvsync_core`; never the co-simulation
(:mod:`auvsync_orchestrator.cosim`, :mod:`auvsync_orchestrator.reference`, :mod:`auvsync_orchestrator.run`: they
import its stores and summary), the CLI or campaigns.
"""

from .store import MemorySink, Results, ResultWriter, RunView, Tee, load_results

__all__ = ["MemorySink", "ResultWriter", "Results", "RunView", "Tee", "load_results"]
