"""Pre-flight: the consensus law linearised at agreement, simulated over a network's exchange.

:func:`linear_exchange` steps the linearised law through the schedule, delays and
losses of :mod:`.preflight_network`'s analysis and returns its contraction per
refresh interval (below 1: a disagreement shrinks).
"""

from __future__ import annotations

import math

import numpy as np

_CYCLES, _PER_CYCLE = 48, 64


def linear_exchange(n: int, links, k, P: float, phases, delays: dict, delivery: dict, estimator: str, loss=None, seed: int = 0):
    """Contraction per refresh interval of the linearised law over this exchange (< 1: the fleet converges).

    The deviations e from the common coordinate obey e_i' = -k_i sum_j a_ij (e_i - e_hat_ij), e_hat_ij being
    what vehicle i holds of j: nothing until j's first packet arrives, then the newest delivered packet's
    e_j (``hold``) or e_j + e_j' x age (``predict``).  Vehicle j broadcasts at phase_j + m P; the packet reaches
    i ``delays[(j, i)]`` later, delivered with probability ``delivery[(j, i)]`` (Gilbert-Elliott ``loss``:
    its chain's draws), seeded.  The moving reference cancels in the deviations (its bias under ``hold`` is
    reported apart).  Euler steps of P / 64 from a zero-mean start; returns the ratio of the disagreement
    |e - mean e| over one refresh interval, averaged over the second half of 48 intervals.
    """
    rng = np.random.default_rng(seed)
    dt = P / _PER_CYCLE
    steps = _CYCLES * _PER_CYCLE
    t = np.arange(steps + 1) * dt
    senders = np.array([j for j, _, _ in links])
    receivers = np.array([i for _, i, _ in links])
    weights = np.array([w for _, _, w in links])
    source = np.full((len(links), steps + 1), -1)  # per link and step: the step at which the newest packet held was sent
    for col, (j, i, _) in enumerate(links):
        m = np.arange(int(math.ceil(steps / _PER_CYCLE)) + 2)
        sent = phases[j] + m * P
        if loss is not None and loss.model == "gilbert_elliott":
            ok, bad = [], 0
            for u, v in rng.random((len(m), 2)):
                bad = (0 if u < loss.p_bg else 1) if bad else (1 if u < loss.p_gb else 0)
                ok.append(v >= (loss.loss_bad if bad else loss.loss_good))
            ok = np.array(ok)
        else:
            ok = rng.random(len(m)) < delivery[(j, i)]
        if not ok.any():
            continue  # never heard from: left out of the receiver's sum (source stays -1)
        sent_step = np.ceil(sent[ok] / dt - 1e-9).astype(int)  # a broadcast starts at the next step, as in the FMU
        arrive_step = np.ceil((sent_step * dt + delays[(j, i)]) / dt - 1e-9).astype(int)
        newest = np.searchsorted(arrive_step, np.arange(steps + 1), side="right") - 1
        source[col] = np.where(newest >= 0, sent_step[np.maximum(newest, 0)], -1)
    e = rng.standard_normal(n)
    e -= e.mean()
    e /= np.linalg.norm(e)
    hist = np.zeros((steps + 1, n))
    rates = np.zeros((steps + 1, n))
    predict = estimator == "predict"
    known = source >= 0
    idx = np.maximum(source, 0)
    w_known = weights[:, None] * known  # 0 until the first packet arrives
    age = t[None, :] - t[idx]
    for s in range(steps + 1):
        i_s = idx[:, s]
        est = hist[i_s, senders]
        if predict:
            est = est + rates[i_s, senders] * age[:, s]
        coupling = np.bincount(receivers, weights=w_known[:, s] * (e[receivers] - est), minlength=n)
        rate = -k * coupling
        hist[s], rates[s] = e, rate
        if s < steps:
            e = e + dt * rate
    half = _CYCLES // 2
    first, last = (float(np.linalg.norm(x - x.mean())) for x in (hist[half * _PER_CYCLE], hist[-1]))
    if not (first > 0.0 and math.isfinite(last)):
        return math.inf if not math.isfinite(last) else 0.0
    return (last / first) ** (1.0 / (_CYCLES - half))
