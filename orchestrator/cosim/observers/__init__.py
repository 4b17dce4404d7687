"""Observers of a run: they watch the values and record them, and never change the run.

* :mod:`.recording`: the recorded outputs read into a row and handed to the results sink;
* :mod:`.divergence`: every recorded row checked, in order, once it is written;
* :mod:`.progress`: how far the run is, for a callback.

May import: :mod:`auvsync_orchestrator.common`, :mod:`auvsync_orchestrator.results` (its stores), :mod:`auvsync_orchestrator.cosim.calls`.
"""
