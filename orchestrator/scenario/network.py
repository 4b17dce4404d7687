"""What the classical theory of linear consensus says of a fleet's graph (used by the pre-flight and the summary).

The ``[network]`` table itself is :mod:`auvsync_orchestrator.scenario.models.network`.
"""

from __future__ import annotations

import math

from auvsync_core.consensus import Graph


def consensus_bounds(graph: Graph, gain: float) -> dict:
    """Classical bounds of linear consensus x' = -k L x on this graph (Olfati-Saber & Murray, IEEE TAC 2004).

    ``delay_max_s``: pi / (2 k lambda_max), the largest uniform delay (own state
    delayed too); ``sampling_max_s``: 2 / (k lambda_max), the largest sampling
    period of the discrete analogue.  ``gain`` is the law's linearised gain.
    """
    import numpy as np

    eig = np.linalg.eigvalsh(np.array(graph.laplacian(), dtype=float))
    lam2, lam_max = float(eig[1]) if len(eig) > 1 else 0.0, float(eig[-1])
    return {
        "lambda_2": lam2,
        "lambda_max": lam_max,
        "gain": gain,
        "delay_max_s": math.pi / (2.0 * gain * lam_max) if lam_max > 0 else math.inf,
        "sampling_max_s": 2.0 / (gain * lam_max) if lam_max > 0 else math.inf,
        "settling_time_scale_s": 1.0 / (gain * lam2) if lam2 > 0 else math.inf,
    }
