"""Pre-flight of a fleet's network: refresh interval, delay and age against tau* and T*; packets that must be lost.

The figures, per directed link (sender j -> receiver i of the union graph),
with the distances of the planned formation (:func:`auvsync_orchestrator.preflight.plan`)
and of the start positions:

* refresh interval P: each vehicle broadcasts once per ``period``
  (periodic) or once per TDMA cycle N x ``slot``;
* delay: packet T_tx = 8 payload / bit_rate, plus d / sound_speed, plus
  ``extra_delay``;
* delivery probability q: the loss model's (``bernoulli``: 1 - p;
  ``gilbert_elliott``: the chain's stationary success rate; ``range``: the
  mean of 1 - p(d) over the mission), times the share of the mission in
  which the schedule does not make the packet overlap the receiver's own
  broadcast (half-duplex) or another packet at the receiver (collision);
* mean interval between deliveries P / q, and the mean age of the
  receiver's information, delay + P E[K^2] / (2 E[K]) with K the number
  of broadcasts from one delivery to the next (a renewal sawtooth; K is
  geometric for Bernoulli loss, E[K^2] / (2 E[K]) = (2 - q) / (2 q), and
  follows from the Gilbert-Elliott chain exactly).

The graph is the union over a switching topology (every link that is ever
up), which makes the collision check conservative there.

Which bound applies (Olfati-Saber & Murray 2004, as docs/guides/acoustic-network.md
explains; ``tau*`` and ``T*`` are those ``run`` prints,
:func:`auvsync_orchestrator.network_table.consensus_bounds`):

* ``predict``: the neighbours' coordinates are extrapolated with their rates,
  so the age is compensated to first order and what remains is a sampled
  exchange: the refresh interval (and its mean under loss) against the
  sampling bound T* = 2 / (k lambda_max).  A delay above tau* is noted (the
  extrapolation uses the sender's rate of the time it sent).

Both bounds are for a law whose *every* state is delayed or sampled, the
vehicle's own too; here a vehicle's own coordinate is exact, so they are
conservative (case1_acoustic with 9 s slots, a 36 s cycle above T* = 31.4 s,
settles at 343 s).  What decides the severity is :func:`linear_exchange`:
the law linearised at agreement, simulated over this very exchange (the
schedule's phases, each link's delay and delivery, the estimator) for 48
refresh intervals.  A disagreement that does not shrink is a warning (the
bounded law then oscillates: case (a) of issue 15 grows x2.4 per 24 s
cycle, and its run ends at a sync error of 1.1); one that shrinks is a note
with its time constant (case1_acoustic: x0.71 per 20 s cycle, 59 s; with
12 s slots 192 s, and its 450 s run ends at 2e-2, still settling).
* ``hold``: a held value is a delayed one: the mean age against the delay
  bound tau* = pi / (2 k lambda_max); and under the moving reference it lags
  by u_hat_0 x age, a bias in vehicle i's coupling of
  b_i = u_hat_0 sum_j a_ij age_ij (mean ages).  At equilibrium every vehicle
  runs at the same speed, k_i atan((L delta)_i + b_i) equal for all i: with
  equal band widths (L delta)_i + b_i is the same for all (exactly), else
  k_i ((L delta)_i + b_i) is (linearised); so L delta = C / k - b with
  C = sum b / sum (1 / k), and the steady synchronisation error is
  max delta - min delta (normalised units; the run's ``sync_error``),
  reported against the 1e-2 the run calls settled.  Where atan saturates
  the law's gain there, k / (1 + y^2), is small, and the time scale
  1 / (gain lambda_2) on which the error is approached is reported with it
  (case1_acoustic with ``hold``: 3.6 rad, on about 2000 s; a 450 s run
  ends at 1.4 rad, its last 90 s at an RMS of 1.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from auvsync_core.consensus import linear_gain

from .network import consensus_bounds
from .preflight_finding import Finding
from .preflight_linear import _CYCLES, linear_exchange

#: the synchronisation error counted as settled below this [normalised units]
SETTLED = 1e-2


def schedule(cfg, n: int) -> tuple:
    """(P, phases): each vehicle's refresh interval and the start of its broadcasts within it [s]."""
    if cfg.mac == "tdma":
        return n * cfg.slot, np.arange(n) * cfg.slot
    phases = cfg.phases if cfg.phases is not None else [i * cfg.period / n for i in range(n)]
    return cfg.period, np.asarray(phases, dtype=float)


def loss_moments(loss) -> tuple:
    """(q, E[K], E[K^2]) of a distance-free loss model: delivery probability and the broadcasts from one delivery to the next."""
    if loss.model == "none":
        return 1.0, 1.0, 1.0
    if loss.model == "bernoulli":
        M, s = np.array([[1.0]]), np.array([1.0 - loss.p])
        pi = np.array([1.0])
    else:  # gilbert_elliott: the chain steps once per packet, then the packet is lost with the new state's probability
        M = np.array([[1.0 - loss.p_gb, loss.p_gb], [loss.p_bg, 1.0 - loss.p_bg]])
        s = np.array([1.0 - loss.loss_good, 1.0 - loss.loss_bad])
        rate = loss.p_gb + loss.p_bg
        pi = np.array([loss.p_bg / rate, loss.p_gb / rate]) if rate > 0 else np.array([1.0, 0.0])
    q = float(pi @ s)
    if q <= 0.0:
        return 0.0, math.inf, math.inf
    MD = M * (1.0 - s)  # M diag(1 - s)
    A = np.eye(len(s)) - MD
    try:
        m1 = np.linalg.solve(A, np.ones(len(s)))
        m2 = np.linalg.solve(A, 1.0 + 2.0 * MD @ m1)
    except np.linalg.LinAlgError:
        return q, math.inf, math.inf
    w = pi * s / q  # the state at a delivery
    return q, float(w @ m1), float(w @ m2)


def _overlap(g, P: float, T: float):
    """True where two windows of length T starting g apart (mod P) overlap."""
    g = np.mod(g, P)
    return (g < T) | (g > P - T)


class _Distances:
    """Distances [m] of linked vehicles over the start positions, then the planned formation (S + 1 samples), on demand."""

    def __init__(self, scenario, mission):
        self.x = np.vstack([[v.x0 for v in scenario.vehicles], mission.x])
        self.y = np.vstack([[v.y0 for v in scenario.vehicles], mission.y])
        self._cache = {}

    def __getitem__(self, pair):
        key = tuple(sorted(pair))
        if key not in self._cache:
            i, j = key
            self._cache[key] = np.hypot(self.x[:, i] - self.x[:, j], self.y[:, i] - self.y[:, j])
        return self._cache[key]


def network_findings(scenario, mission) -> list:
    """The network's findings: collisions, lost links, delivery and age, and the bounds of linear consensus."""
    if not (scenario.fleet and scenario.network is not None and scenario.network.mac != "ideal"):
        return []
    x = _exchange(scenario, mission)
    findings, lost_by_schedule, sometimes = _collision_findings(x)
    stats = _link_stats(x)
    findings += _link_loss_findings(x, stats, lost_by_schedule)
    return findings + _exchange_findings(scenario, x, stats, lost_by_schedule, sometimes)


@dataclass(frozen=True)
class _Exchange:
    """What the findings of the packet exchange share: the schedule, the distances, who hears whom and when it fails."""

    cfg: object  # the NetworkConfig
    names: list
    n: int
    graph: object
    bounds: dict  # consensus_bounds of the graph
    tau_star: float  # delay bound [s]
    T_star: float  # sampling bound [s]
    lam_max: float
    P: float  # broadcast period [s]
    phases: object  # broadcast phase per vehicle [s]
    T: float  # packet duration [s]
    D: object  # distances over the mission
    nbrs: list
    directed: list  # (sender j, receiver i) per link
    prop: dict  # propagation delay per link over the mission [s]
    prop_max: float
    hit: dict  # the receiver is sending while the packet arrives, per link and sample
    collide: dict  # two packets overlap at the receiver, per link and sample


def _exchange(scenario, mission) -> _Exchange:
    """Who hears whom, how late, and when a packet overlaps a broadcast (half-duplex) or another packet (collision)."""
    cfg = scenario.network
    names = [v.name for v in scenario.vehicles]
    n = len(names)
    graph = scenario.sync.graph
    bounds = consensus_bounds(graph, linear_gain(scenario.sync.bands))
    tau_star, T_star, lam_max = bounds["delay_max_s"], bounds["sampling_max_s"], bounds["lambda_max"]
    P, phases = schedule(cfg, n)
    T = cfg.tx_duration
    D = _Distances(scenario, mission)
    nbrs = graph.neighbours()
    directed = [(j, i) for i in range(n) for j, _ in nbrs[i]]  # sender j -> receiver i
    # start of reception after the start of the broadcast [s], per link
    prop = {link: D[link] / cfg.sound_speed + cfg.extra_delay for link in directed}
    prop_max = max(float(a.max()) for a in prop.values())
    hit = {link: np.zeros(len(D.x), dtype=bool) for link in directed}
    collide = {link: np.zeros(len(D.x), dtype=bool) for link in directed}
    for j, i in directed:  # i is sending while j's packet reaches it
        hit[(j, i)] |= _overlap(phases[i] - phases[j] - prop[(j, i)], P, T)
    for i in range(n):  # two packets overlap at receiver i
        senders = [j for j, _ in nbrs[i]]
        for a in range(len(senders)):
            for b in range(a + 1, len(senders)):
                j, k = senders[a], senders[b]
                both = _overlap(phases[k] + prop[(k, i)] - phases[j] - prop[(j, i)], P, T)
                collide[(j, i)] |= both
                collide[(k, i)] |= both
    return _Exchange(cfg, names, n, graph, bounds, tau_star, T_star, lam_max, P, phases, T, D, nbrs, directed, prop, prop_max,
                     hit, collide)


def _unpack(x: _Exchange) -> tuple:
    """The fields of ``x`` in their order (each findings function names the ones it reads)."""
    return tuple(getattr(x, f.name) for f in fields(x))


def _collision_findings(x) -> tuple:
    """(findings, links lost by the schedule, {link: share of the mission lost}) of the overlaps."""
    (cfg, names, n, graph, bounds, tau_star, T_star, lam_max, P, phases,
     T, D, nbrs, directed, prop, prop_max, hit, collide) = _unpack(x)
    findings = []
    lost_by_schedule = [link for link in directed if np.all(hit[link] | collide[link])]
    if lost_by_schedule:
        kind = "TDMA slots" if cfg.mac == "tdma" else "broadcast phases"
        stagger = float(np.min(np.diff(np.sort(np.concatenate([phases, [phases.min() + P]])))))
        shown = ", ".join(f"{names[j]} -> {names[i]}" for j, i in lost_by_schedule[:8]) + (" ..." if len(lost_by_schedule) > 8 else "")
        why = ("overlap the receiver's own broadcast (half-duplex) or another packet at it (collision)")
        if cfg.mac == "tdma":
            remedy = (f"make every slot hold packet + propagation + extra_delay: slot >= {T + prop_max:.3g} s "
                      f"(now {cfg.slot:g} s), or shorten the packet (payload_bytes, bit_rate)")
        else:
            fit = stagger - prop_max  # the longest packet that clears the next broadcast
            shorter = (f"a packet shorter than {fit:.3g} s (payload_bytes <= {math.floor(fit * cfg.bit_rate / 8.0)} at "
                       f"{cfg.bit_rate:g} bit/s, or bit_rate >= {8 * cfg.payload_bytes / fit:.3g} bit/s for {cfg.payload_bytes} B)"
                       if fit > 0 else "a shorter packet")
            remedy = (f"{shorter}, or stagger the broadcasts by more than one packet: period >= {n * (T + prop_max):.3g} s "
                      f"for {n} evenly staggered vehicles (mind the sampling bound T* = {T_star:.3g} s), or explicit phases")
        findings.append(Finding(
            "collision", "warning",
            f"network ({cfg.mac}): with {cfg.payload_bytes} B at {cfg.bit_rate:g} bit/s every packet takes {T:.3g} s and arrives up to "
            f"{prop_max:.3g} s later (propagation + extra_delay), more than the {stagger:.3g} s between the {kind} of two vehicles "
            f"allow: every packet on {len(lost_by_schedule)} of {len(directed)} links "
            f"({shown}) must {why}" + (" whenever both send (event trigger)" if cfg.trigger is not None else ""),
            remedy, tuple(sorted({names[i] for link in lost_by_schedule for i in link})),
            links=tuple((names[j], names[i]) for j, i in lost_by_schedule),
            numbers={"packet_s": T, "stagger_s": stagger, "refresh_interval_s": P, "links_lost": len(lost_by_schedule),
                     "links": len(directed)}))
    sometimes = {link: float(np.mean(hit[link] | collide[link])) for link in directed if link not in lost_by_schedule}
    sometimes = {link: f for link, f in sometimes.items() if f > 0.0}
    if sometimes:
        worst_link = max(sometimes, key=sometimes.get)
        findings.append(Finding(
            "collision", "info",
            f"network ({cfg.mac}): as the distances change, packets overlap the receiver's own broadcast or another packet on "
            f"{len(sometimes)} link(s) for part of the mission (up to {100 * sometimes[worst_link]:.0f} % of it on "
            f"{names[worst_link[0]]} -> {names[worst_link[1]]})",
            "a shorter packet or a longer guard / stagger clears them", tuple(sorted({names[i] for link in sometimes for i in link})),
            links=tuple((names[j], names[i]) for j, i in sometimes), numbers={"share_max": sometimes[worst_link]}))
    return findings, lost_by_schedule, sometimes


def _link_stats(x) -> dict:
    """Per directed link: (delivery, mean refresh interval [s], mean age [s], least and greatest distance [m])."""
    (cfg, names, n, graph, bounds, tau_star, T_star, lam_max, P, phases,
     T, D, nbrs, directed, prop, prop_max, hit, collide) = _unpack(x)
    # delivery and age per link
    q0, EK, EK2 = loss_moments(cfg.loss) if cfg.loss.model != "range" else (1.0, 1.0, 1.0)
    stats = {}
    for j, i in directed:
        free = ~(hit[(j, i)] | collide[(j, i)])
        d = D[(j, i)]
        if cfg.loss.model == "range":
            p = np.where(d > cfg.loss.range_max, 1.0, cfg.loss.p_at_range_max * (d / cfg.loss.range_max) ** 4)
            q = float(np.mean((1.0 - p) * free))
        else:
            q = q0 * float(np.mean(free))
        if q <= 0.0:
            interval = age = math.inf
        else:
            exact = cfg.loss.model != "range" and bool(np.all(free))
            ratio = EK2 / (2.0 * EK) if exact else (2.0 - q) / (2.0 * q)
            interval = P * (EK if exact else 1.0 / q)
            age = T + float(np.mean(prop[(j, i)])) + P * ratio
        stats[(j, i)] = (q, interval, age, float(d.min()), float(d.max()))
    return stats


def _link_loss_findings(x, stats, lost_by_schedule) -> list:
    (cfg, names, n, graph, bounds, tau_star, T_star, lam_max, P, phases,
     T, D, nbrs, directed, prop, prop_max, hit, collide) = _unpack(x)
    findings = []
    certain = [link for link, s in stats.items() if s[0] <= 0.0 and link not in lost_by_schedule]
    if certain:
        shown = ", ".join(f"{names[j]} -> {names[i]} ({stats[(j, i)][3]:.0f}-{stats[(j, i)][4]:.0f} m)" for j, i in certain[:8])
        if cfg.loss.model == "range":
            why, remedy = (f"beyond range_max = {cfg.loss.range_max:g} m all along the mission",
                           "bring the vehicles within range_max (paths, formation), or drop these links from the graph")
        else:
            why, remedy = f"the loss model ({cfg.loss.model}) loses every packet", "lower the loss probabilities"
        findings.append(Finding(
            "link_loss", "warning",
            f"network: every packet is lost on {len(certain)} of {len(directed)} links ({shown}): {why}; "
            "a neighbour that is never heard from is left out of the receiver's sum",
            remedy, tuple(sorted({names[i] for link in certain for i in link})),
            links=tuple((names[j], names[i]) for j, i in certain), numbers={"links_lost": len(certain), "links": len(directed)}))
    return findings


def _exchange_findings(scenario, x, stats, lost_by_schedule, sometimes) -> list:
    """The worst link's refresh and age against the sampling and delay bounds, and the linearised law over this exchange."""
    (cfg, names, n, graph, bounds, tau_star, T_star, lam_max, P, phases,
     T, D, nbrs, directed, prop, prop_max, hit, collide) = _unpack(x)
    findings = []
    heard = {link: s for link, s in stats.items() if s[0] > 0.0}
    if not heard:
        return findings
    worst = max(heard, key=lambda link: (heard[link][1], heard[link][2]))
    q, interval, age, _, d_max = heard[worst]
    link_text = f"{names[worst[0]]} -> {names[worst[1]]}"
    delay = T + prop_max
    width = max(b.u_max - b.u_min for b in scenario.sync.bands)
    numbers = {"refresh_interval_s": P, "packet_s": T, "delay_max_s": delay, "extra_delay_s": cfg.extra_delay,
               "delivery_worst": q, "interval_mean_worst_s": interval, "age_mean_worst_s": age,
               "tau_star_s": tau_star, "T_star_s": T_star, "lambda_2": bounds["lambda_2"], "lambda_max": lam_max, "gain_1_s": bounds["gain"]}
    schedule_text = f"cycle {n} x {cfg.slot:g} s" if cfg.mac == "tdma" else f"period {cfg.period:g} s"
    # the linearised law over this very exchange: does it contract, and how fast?
    k = np.array([(b.u_max - b.u_min) / (2.0 * math.pi) for b in scenario.sync.bands])
    links = [(j, i, w) for i in range(n) for j, w in nbrs[i]]
    delays = {link: T + float(np.mean(prop[link])) for link in directed}
    delivery = {link: stats[link][0] for link in directed}
    ge = cfg.loss if cfg.loss.model == "gilbert_elliott" and not lost_by_schedule and not sometimes else None
    rho = linear_exchange(n, links, k, P, phases, delays, delivery, cfg.estimator, ge, cfg.seed)
    tau_c = -P / math.log(rho) if 0.0 < rho < 1.0 else math.inf
    numbers.update(contraction_per_interval=rho, time_constant_s=tau_c)
    simulated = (f"the law linearised at agreement, simulated over this exchange ({_CYCLES} refresh intervals, the schedule, "
                 f"delays and losses as above), "
                 + (f"shrinks a disagreement x{rho:.3g} per interval (time constant {tau_c:.3g} s)" if rho < 1.0
                    else f"grows a disagreement x{rho:.3g} per interval: it does not converge"))
    findings.append(Finding(
        "network", "info",
        f"network ({cfg.mac}, {cfg.estimator}): every vehicle broadcasts every {P:.3g} s ({schedule_text}); a packet takes {T:.3g} s "
        f"+ at most {prop_max - cfg.extra_delay:.3g} s propagation + {cfg.extra_delay:g} s extra_delay; "
        f"the worst link {link_text} delivers {100 * q:.0f} % (loss {cfg.loss.model}): a fresh value every {interval:.3g} s "
        f"on average, mean age {age:.3g} s.  Bounds (lambda_max {lam_max:.3g}, k {bounds['gain']:.3g} 1/s): "
        f"predict is held to the sampling bound T* = {T_star:.3g} s, hold to the delay bound tau* = {tau_star:.3g} s; "
        + (f"linearised over this exchange a disagreement shrinks x{rho:.3g} per interval (time constant {tau_c:.3g} s)"
           if rho < 1.0 else f"linearised over this exchange a disagreement grows x{rho:.3g} per interval")
        + ("; the event trigger sends at most this often" if cfg.trigger is not None else ""),
        "", (), links=(tuple(names[k] for k in worst),), numbers=numbers))
    band_max = 4.0 * math.pi / (P * lam_max)
    need = T_star if P > T_star else T_star * q
    remedy = (f"narrow the speed bands to a width u_max - u_min of at most {band_max * (q if P <= T_star else 1.0):.3g} 1/s "
              f"(now {width:.3g} 1/s; m/s for rho = 1 m; then the interval is below T* = 4 pi / (width lambda_max)), or shorten the "
              + (f"cycle below {need:.3g} s ({_slot_fit(cfg, need / len(names))})" if cfg.mac == "tdma" else f"period below {need:.3g} s")
              + (", or lower the loss" if P <= T_star else "") + ", or a sparser graph (smaller lambda_max)")
    if cfg.estimator == "predict":
        above = P > T_star or interval > T_star
        bound = (f"the refresh interval {P:.3g} s ({schedule_text}) is above the sampling bound T* = {T_star:.3g} s" if P > T_star else
                 f"the worst link {link_text} gets a fresh value every {interval:.3g} s on average under the loss model, "
                 f"{'above' if interval > T_star else 'below'} the sampling bound T* = {T_star:.3g} s (the refresh interval itself is {P:.3g} s)")
        if rho >= 1.0 or above:
            findings.append(Finding(
                "sampling", "warning" if rho >= 1.0 else "info",
                f"network ({cfg.mac}, predict): {bound}; {simulated}"
                + ("; expect a bounded oscillation rather than synchronisation" if rho >= 1.0 else
                   " (T* is the bound of a law whose own state is sampled too: conservative here)"),
                remedy if rho >= 1.0 else "", tuple(names), links=(tuple(names[k] for k in worst),), numbers=numbers))
        if delay > tau_star:
            findings.append(Finding(
                "delay", "info",
                f"network ({cfg.mac}, predict): a packet is {delay:.3g} s old when it arrives (packet {T:.3g} s + propagation + "
                f"extra_delay {cfg.extra_delay:g} s), above the delay bound tau* = {tau_star:.3g} s; predict extrapolates over it "
                "with the sender's rate of then (exact at a steady speed, not while speeds change): included in the simulation above",
                "", tuple(names), numbers=numbers))
    else:
        if rho >= 1.0 or age > tau_star:
            findings.append(Finding(
                "delay", "warning" if rho >= 1.0 else "info",
                f"network ({cfg.mac}, hold): the worst link {link_text} holds values {age:.3g} s old on average, "
                f"{'above' if age > tau_star else 'below'} the delay bound tau* = {tau_star:.3g} s; {simulated}",
                ("use estimator = \"predict\", or " + remedy) if rho >= 1.0 else "", tuple(names),
                links=(tuple(names[k] for k in worst),), numbers=numbers))
        findings += _hold_findings(scenario, cfg, names, nbrs, heard, P, worst, age)
    return findings


def _slot_fit(cfg, slot: float) -> str:
    """What a TDMA slot of ``slot`` seconds asks of the packet."""
    packet = slot - cfg.guard
    if packet <= 0.0:
        return f"slots of at most {slot:.3g} s, less than the guard of {cfg.guard:g} s alone"
    return (f"slots of at most {slot:.3g} s: with the guard of {cfg.guard:g} s a packet of at most {packet:.3g} s, "
            f"i.e. bit_rate >= {8 * cfg.payload_bytes / packet:.3g} bit/s for {cfg.payload_bytes} B")


def _hold_findings(scenario, cfg, names, nbrs, heard, P, worst, age) -> list:
    out = []
    # the bias of held values under the moving reference
    bands = scenario.sync.bands
    u0 = bands[0].mid
    n = len(names)
    k = np.array([(band.u_max - band.u_min) / (2.0 * math.pi) for band in bands])
    L = np.array(scenario.sync.graph.laplacian(), dtype=float)
    b_mean = np.zeros(n)
    for i in range(n):
        for j, w in nbrs[i]:
            s = heard.get((j, i))
            b_mean[i] += w * u0 * (s[2] if s is not None else 0.0)
    C = b_mean.sum() / np.sum(1.0 / k)
    z = C / k - b_mean  # L delta at the equilibrium
    delta = np.linalg.pinv(L) @ z
    error = float(delta.max() - delta.min())
    # how fast: the law's gain at the coupling each vehicle then sees, y_i = z_i + b_i, is k_i atan'(y_i) = k_i / (1 + y_i^2)
    slope = float(np.mean(k / (1.0 + (z + b_mean) ** 2)))
    lam2 = float(np.linalg.eigvalsh(L)[1])
    settle = 1.0 / (slope * lam2) if slope * lam2 > 0 else math.inf
    hi, lo = int(np.argmax(delta)), int(np.argmin(delta))
    severity = "warning" if error > SETTLED else "info"
    out.append(Finding(
        "hold_bias", severity,
        f"network ({cfg.mac}, hold): held values lag the moving reference by u_hat_0 x age ({u0:.3g} 1/s x a mean age of up to {age:.3g} s); "
        f"with the vehicles' different neighbourhoods this leaves a steady synchronisation error of about {error:.3g} "
        f"(normalised units, between {names[hi]} and {names[lo]}; the law's equilibrium under the mean ages, approached on a "
        f"time scale of about {settle:.3g} s: the law's gain at the coupling the vehicles then see is {slope:.3g} 1/s)"
        + (f", above the {SETTLED:g} the run calls settled" if error > SETTLED else ""),
        "use estimator = \"predict\" (it removes this bias), or shorten the refresh interval", (names[hi], names[lo]),
        numbers={"sync_error_expected": error, "time_scale_s": settle, "u_hat_0_1_s": u0,
                 "settled": SETTLED}))
    return out



#: the linearised exchange is simulated over this many refresh intervals, at this many steps each
