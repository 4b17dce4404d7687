"""``[network]`` (+ ``loss``, a union on ``model``; ``trigger``; ``[[network.topology]]``) and graphs.

Keys, defaults and meaning are those of :mod:`auvsync_core.network`; docs/guides/acoustic-network.md
("The `[network]` table") lists them with their sources.  The rules that
involve several keys (a slot holds a packet, phases lie in a period, a trigger
needs a MAC that sends) are :meth:`auvsync_core.network.NetworkConfig.check`'s.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Discriminator, Field, PlainValidator, Tag, ValidationInfo, WithJsonSchema

from auvsync_core import SEED_MAX
from auvsync_core.consensus import Graph, GraphError
from auvsync_core.network import ESTIMATORS, MACS

from .base import Msg, Seed, Table, fail, key, number, numbers, show, tables

_PROBABILITY = Msg(rules={"range": "a probability must lie in [0, 1], got {number}"}, number=True)


Probability = Annotated[float, Field(ge=0, le=1), _PROBABILITY]


def _only(model: str, names) -> dict:
    return {name: f'only used with model = "{model}"' for name in names}


_BERNOULLI = ("p",)
_GILBERT = ("p_gb", "p_bg", "loss_good", "loss_bad")
_RANGE = ("range_max", "p_at_range_max")


class NoLoss(Table):
    TAG: ClassVar[str] = "none"
    EXTRA_RULES: ClassVar[dict] = {**_only("bernoulli", _BERNOULLI), **_only("gilbert_elliott", _GILBERT), **_only("range", _RANGE)}
    model: Literal["none"] = key("none", description="loss model: no packet is lost", unit="-")


class BernoulliLoss(Table):
    TAG: ClassVar[str] = "bernoulli"
    EXTRA_RULES: ClassVar[dict] = {**_only("gilbert_elliott", _GILBERT), **_only("range", _RANGE)}
    model: Literal["bernoulli"] = key(description="loss model: each packet lost independently with probability p", unit="-")
    p: Probability = number("loss probability of each packet, in [0, 1]", 0.0, unit="1")


class GilbertElliottLoss(Table):
    TAG: ClassVar[str] = "gilbert_elliott"
    EXTRA_RULES: ClassVar[dict] = {**_only("bernoulli", _BERNOULLI), **_only("range", _RANGE)}
    model: Literal["gilbert_elliott"] = key(description="loss model: a two-state Markov chain per link, stepped per packet", unit="-")
    p_gb: Probability = number("probability per packet of going from the good to the bad state, in [0, 1]", 0.0, unit="1")
    p_bg: Probability = number("probability per packet of going from the bad to the good state, in [0, 1]", 1.0, unit="1")
    loss_good: Probability = number("loss probability in the good state, in [0, 1]", 0.0, unit="1")
    loss_bad: Probability = number("loss probability in the bad state, in [0, 1]", 1.0, unit="1")


class RangeLoss(Table):
    TAG: ClassVar[str] = "range"
    EXTRA_RULES: ClassVar[dict] = {**_only("bernoulli", _BERNOULLI), **_only("gilbert_elliott", _GILBERT)}
    model: Literal["range"] = key(description="loss model: p = p_at_range_max (d / range_max)^4 by distance d, 1 beyond range_max", unit="-")
    range_max: Annotated[float, Field(gt=0), Msg(rules={"range": "must be a finite distance > 0 m, got {number}"}, number=True)] = number(
        "range of the modem, > 0: every packet beyond it is lost", 2000.0, unit="m")
    p_at_range_max: Probability = number("loss probability at range_max, in [0, 1]", 1.0, unit="1")


def _tag(model_key: str, default: str):
    def tag(value):
        if isinstance(value, dict):
            return value.get(model_key, default)
        return default  # not a table: the default variant says so

    tag.__name__ = model_key  # pydantic names the discriminator "<name>()" in its errors
    return tag


LOSSES = (NoLoss, BernoulliLoss, GilbertElliottLoss, RangeLoss)
LossTable = Annotated[
    Annotated[NoLoss, Tag("none")] | Annotated[BernoulliLoss, Tag("bernoulli")]
    | Annotated[GilbertElliottLoss, Tag("gilbert_elliott")] | Annotated[RangeLoss, Tag("range")],
    Discriminator(_tag("model", "none")),
]

_NONNEGATIVE = Msg(rules={"range": "must be finite and >= 0, got {number}"}, number=True)


class TriggerTable(Table):
    """Event-triggered broadcasting: send only when the neighbours' estimate of me is off by more than c0 + c1 exp(-alpha t)."""

    c0: Annotated[float, Field(ge=0), _NONNEGATIVE] = number("constant part of the threshold, >= 0", 0.0, unit="xi/rho")
    c1: Annotated[float, Field(ge=0), _NONNEGATIVE] = number("decaying part of the threshold, >= 0", 0.0, unit="xi/rho")
    alpha: Annotated[float, Field(ge=0), _NONNEGATIVE] = number("decay rate of the threshold, >= 0", 0.0, unit="1/s")


def _edges(value: Any, info: ValidationInfo) -> Graph:
    """``edges``: [i, j] or [i, j, weight] with vehicle numbers 1..n, as a Graph."""
    n = (info.context or {}).get("n", 0)
    if not isinstance(value, list) or not all(isinstance(e, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in e)
                                              for e in value):
        raise fail(f"must be a list of [i, j] pairs of vehicle numbers 1..{n}")
    for k, e in enumerate(value):
        if len(e) >= 2 and not all(isinstance(x, int) or (math.isfinite(x) and x.is_integer()) for x in e[:2]):
            raise fail(f"vehicle numbers must be integers, got {show(e)}", at=k)
        if len(e) > 2:
            try:
                finite = math.isfinite(float(e[2]))
            except OverflowError:
                    raise fail(f"must be a finite number, got an integer too large for a float ({show(e[2])})", at=[k, 2]) from None
            if not finite:
                    raise fail(f"the weight must be a finite number, got {show(e[2])}", at=[k, 2])
    try:
        return Graph.from_edges(n, [tuple(int(x) if i < 2 else float(x) for i, x in enumerate(e)) for e in value])
    except GraphError as err:
        raise fail(str(err)) from None


EDGES_SCHEMA = {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 3}}
Edges = Annotated[Any, PlainValidator(_edges), WithJsonSchema(EDGES_SCHEMA)]


class TopologyPhase(Table):
    """One phase of a schedule of graphs: these links hold from t_start until the next phase."""

    t_start: float = number("start of the phase, >= 0; the first is 0, then increasing", ge=0, unit="s")
    edges: Edges = key(description="undirected links [i, j] or [i, j, weight] between vehicle numbers 1..N (weights dimensionless)", unit="-")


class NetworkTable(Table):
    """The fleet's acoustic network: medium access, packets, delays, losses, estimator."""

    mac: Literal[MACS] = key("ideal", description=f"medium access: one of {list(MACS)} (ideal: exact, continuous exchange)", unit="-")
    phases: numbers("n") | None = key(None, description="per-vehicle phases of periodic broadcasts, one per vehicle, in "
                                       "[0, period); default staggered (i - 1) period / N", unit="s")
    period: float = number("period of the periodic broadcasts, > 0", 5.0, gt=0, unit="s")
    slot: float = number("TDMA slot, one per vehicle in vehicle order, > 0; holds a packet plus the guard", 5.0, gt=0, unit="s")
    guard: float = number("end of every TDMA slot left for propagation, >= 0", 1.0, ge=0, unit="s")
    payload_bytes: Annotated[int, Field(ge=1, le=SEED_MAX), Msg(why=" (a 32-bit FMI Integer)", span=f"in 1..{SEED_MAX}")] = key(
        32, description="packet length", unit="B")
    bit_rate: float = number("bit rate of the modem, > 0: a packet takes 8 payload_bytes / bit_rate s to send", 80.0, gt=0, unit="bit/s")
    bits: Annotated[int, Field(ge=0, le=52), Msg(why=" (0: no quantisation)", span="in 0..52")] = key(
        0, description="bits of the quantisation of xi and xi_dot in packets (0: none)", unit="bit")
    xi_range: float = number("quantisation range of xi, +-xi_range, > 0", 65536.0, gt=0, unit="m")
    xi_dot_range: float = number("quantisation range of xi_dot, +-xi_dot_range, > 0", 8.0, gt=0, unit="m/s")
    sound_speed: float = number("speed of sound in water, > 0", 1500.0, gt=0, unit="m/s")
    extra_delay: float = number("latency added to every packet (processing, relays), >= 0", 0.0, ge=0, unit="s")
    seed: Seed = key(0, description="seed of the per-link loss generators (an integer)", unit="1")
    estimator: Literal[ESTIMATORS] = key("predict", description='neighbour estimate: "hold" the last xi, or "predict" xi + xi_dot age', unit="-")
    topology_period: float = number("period of the [[network.topology]] schedule, >= 0 (0: it never repeats)", 0.0, ge=0, unit="s")
    loss: LossTable = key(None, description="packet losses per directed link, deterministic for a seed (default: none)", unit="-")
    trigger: TriggerTable | None = key(None, description="event-triggered broadcasting (default: send at every opportunity)", unit="-")
    topology: tables(TopologyPhase, "topology") = key(None, description="a schedule of graphs instead of [sync] edges", unit="-")
