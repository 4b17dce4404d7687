"""``auvsync report RUN_DIR``: one self-contained HTML page of a run, to open offline from ``file://``.

* :mod:`.replay`: what the page's replay of the fleet draws, taken from the run's folder
  (positions and headings at most :data:`~.replay.MAX_FRAMES` recorded rows, the paths,
  the formation links, the packets in flight from ``network_events.csv``, the
  synchronisation error), as one JSON document;
* :mod:`.folder`: what the page reads from the folder (``summary.json``, the results, the figures),
  checked first: a folder someone sent is not trusted (no link out of it is followed, a figure
  must be a PNG or GIF, a summary or results file no run writes is a one-line refusal);
* :mod:`.events`: the packet log, row by row, thinned to :data:`~.events.MAX_EVENTS` rows;
* :mod:`.page`: the page: ``summary.json`` as tables, the folder's figures (made for the
  page when the run had no ``--plot``) and the replay (an SVG drawn by ``replay.js``,
  a time slider and a play button), everything inlined (no CDN, no external
  script, style or font); every value from the folder enters it as escaped text or as JSON
  escaped for a ``<script>`` element, and a Content-Security-Policy lets only its own script
  and style run;
* :mod:`.command`: the ``auvsync report`` handler.

May import: :mod:`auvsync_orchestrator.results` and its figures (:mod:`auvsync_orchestrator.results.figures`),
:mod:`auvsync_orchestrator.scenario`, :mod:`auvsync_orchestrator.common` and :mod:`auvsync_core`; never the
co-simulation or the pipeline of a run (:mod:`auvsync_orchestrator.cosim`, :mod:`auvsync_orchestrator.reference`,
:mod:`auvsync_orchestrator.run`): a report reads what a run left, it runs nothing.
"""
