"""What a run leaves: the stores of its rows, its summary, its figures.

* :mod:`.store`: rows streamed to Parquet or CSV and read back (:func:`load_results`);
* :mod:`.summary`, :mod:`.network`, :mod:`.sea`, :mod:`.separation`: ``summary.json``;
* :mod:`.figures`: the figures of ``--plot``.

May import: :mod:`orchestrator.common`, :mod:`orchestrator.scenario`, :mod:`orchestrator.fmus`
(the names of the system's instances).
"""
