"""The C sync FMU against the Python sync FMU: the same parameters and inputs, step by step (fmpy, FMI 2 and 3).

Both FMUs are built for N = 2..8; each pair runs two networks (one per FMI version) of the four below
with the same input sequence, and every output (speed commands, normalised coordinates, counters, ages)
must be equal (==) at every step, and the two packet event logs identical.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from auvsync_orchestrator.fmus import build
from auvsync_orchestrator.fmus.cfmu import package
from auvsync_sync_fmu.slave import link_capacity

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")

SIZES = range(2, 9)
PAIR = Path(__file__).parent / "c_sync_pair.py"


def _ring(n):
    return [(1, 2, 1.0, 0.0, 1e30)] if n == 2 else [(i, i % n + 1, 1.0 + 0.25 * (i % 3), 0.0, 1e30) for i in range(1, n + 1)]


def _switching(n):
    """The ring in two halves that alternate within a period of 20 s (their union is the ring)."""
    return [(i, j, w, 0.0 if k % 2 else 7.5, 12.5 if k % 2 else 20.0) for k, (i, j, w, _, _) in enumerate(_ring(n))]


def _outages(n):
    out = [(i, j, w, 0.0, 8.0 + 3.0 * k) for k, (i, j, w, _, _) in enumerate(_ring(n))]
    return out + [(i, j, w, 10.0 + 3.0 * k, 1e30) for k, (i, j, w, _, _) in enumerate(_ring(n))]


#: (integer and real parameters, links)
NETWORKS = (
    ({"mac": 1, "payload_bytes": 8, "loss_model": 1, "loss_p": 0.3, "estimator": 0, "seed": 11}, _ring),
    ({"mac": 2, "slot": 3.0, "guard": 0.5, "payload_bytes": 20, "loss_model": 2, "loss_p_gb": 0.2, "loss_p_bg": 0.4,
      "loss_good": 0.05, "loss_bad": 0.9, "trigger": 1, "trigger_c0": 0.002, "trigger_c1": 0.05, "trigger_alpha": 0.05,
      "seed": 2**31 - 1}, _ring),
    ({"mac": 1, "payload_bytes": 8, "loss_model": 3, "loss_range_max": 2500.0, "loss_p_at_range_max": 0.5,
      "bits": 10, "xi_range": 512.0, "extra_delay": 0.3, "topology_period": 20.0}, _switching),
    ({"mac": 2, "slot": 5.0, "guard": 1.0, "estimator": 1}, _outages),
    ({"mac": 0}, _outages),
)


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    """(fmi, n) -> (Python FMU, C FMU), each pair built on first use."""
    out = tmp_path_factory.mktemp("sync_pairs")
    built = {}

    def pair(fmi, n):
        if (fmi, n) not in built:
            spec = build.sync_spec(n, fmi)
            c, _ = package.build_c_fmu(spec, out, platforms=["x86_64-linux"])
            built[fmi, n] = (build.build_fmu(spec, out / "py"), c)
        return built[fmi, n]

    return pair


def _run(tmp_path, fmi, n, network, t0, h, steps, py_fmu, c_fmu):
    """Drive the pair (or the C FMU alone when py_fmu is None) in a clean interpreter; its result and the two logs."""
    params, links = network
    rows = links(n)
    table = list(map(list, zip(*(rows + [(0, 0, 1.0, 0.0, 1e30)] * (link_capacity(n) - len(rows))))))
    logs = [tmp_path / "py.csv", tmp_path / "c.csv"]
    spec = {"python": None if py_fmu is None else str(py_fmu), "c": str(c_fmu), "fmi": fmi, "n": n, "parameters": params,
            "links": table, "t0": t0, "h": h, "steps": steps, "logs": [str(p) for p in logs]}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run([sys.executable, "-I", str(PAIR), str(tmp_path / "spec.json")], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout)
    assert result["mismatch"] is None, result["mismatch"]
    return result["last"], [p.read_text() if p.exists() else None for p in logs]


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("n", SIZES)
def test_c_sync_fmu_equals_the_python_one_step_by_step(pairs, tmp_path, fmi, n):
    network = NETWORKS[(n + fmi) % len(NETWORKS)]
    if network[0]["mac"] == 1:  # periodic: 0.8 s packets, staggered 1.5 s apart
        network = ({**network[0], "period": 1.5 * n}, network[1])
    t0, h, steps = (1.5, 0.1, 450) if n % 2 else (0.0, 0.05, 800)
    last, (py_log, c_log) = _run(tmp_path, fmi, n, network, t0, h, steps, *pairs(fmi, n))
    assert c_log == py_log
    params = network[0]
    if params["mac"]:
        assert py_log.count(",sent,") > 5 and py_log.count(",delivered,") > 5, py_log[:400]
        assert last["age"] != [0.0] * n and sum(last["tx"]) > 5 and all(isinstance(v, int) for v in last["tx"])
    else:
        assert py_log == "time,event,sender,receiver,stamp\n" and last["tx"] == [0] * n


#: a lossy TDMA network for large fleets: 0.8 s packets in 1.5 s slots, Gilbert-Elliott losses on every link
LOSSY_TDMA = ({"mac": 2, "slot": 1.5, "guard": 0.5, "payload_bytes": 8, "loss_model": 2, "loss_p_gb": 0.2, "loss_p_bg": 0.4,
               "loss_good": 0.05, "loss_bad": 0.9, "seed": 7}, _ring)


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_c_sync_fmu_for_32_vehicles_equals_the_python_one_on_a_lossy_tdma_network(pairs, tmp_path, fmi):
    n = 32  # twice the fleet the C network was once capped at; one TDMA round is 48 s, the run four rounds
    last, (py_log, c_log) = _run(tmp_path, fmi, n, LOSSY_TDMA, 1.5, 0.25, 800, *pairs(fmi, n))
    assert c_log == py_log
    assert py_log.count(",sent,") >= 4 * n and py_log.count(",delivered,") > 4 * n
    assert py_log.count(",lost_channel,") > n  # the losses are drawn, and drawn alike
    assert min(last["tx"]) >= 4 and sum(last["lost"]) > n
    assert all(0.0 < a <= 0.25 * 800 for a in last["age"]) and min(last["age"]) < 48.0 + 10.0  # someone heard all of the last round


@pytest.mark.parametrize(("fmi", "n"), ((2, 17), (3, 256)))
def test_a_c_sync_fmu_beyond_16_vehicles_initialises_and_steps(tmp_path, fmi, n):
    c_fmu, _ = package.build_c_fmu(build.sync_spec(n, fmi), tmp_path, platforms=["x86_64-linux"])
    steps = 400 if n < 64 else 140  # 256 vehicles: a 384 s round, the first 35 s of it
    last, (_, c_log) = _run(tmp_path, fmi, n, LOSSY_TDMA, 0.0, 0.25, steps, None, c_fmu)
    # vehicle i's slots start at (m N + i) 1.5 s (the event trigger is off: every slot sends); the last step starts at
    # (steps - 1) 0.25 s, and a slot at the very end may fall either side of it
    sent, end = c_log.count(",sent,"), (steps - 1) * 0.25
    slots = sum(1 for i in range(n) for m in range(steps) if (m * n + i) * 1.5 <= end)
    assert sent == sum(last["tx"]) and slots - 1 <= sent <= slots + 1 and sent > min(n, 20)
    assert c_log.count(",delivered,") == sum(last["rx"]) > 0 and len(last["u_d"]) == n
    # eq. (21): u_d = rho ratio (mid - (u_max - u_min) atan(L e) / 2 pi), mid 1, a quarter of the band <= 0.25, ratio 1 +- 0.02
    assert all(0.98 * 0.75 <= u / (5.0 + 3.0 * i) <= 1.02 * 1.25 for i, u in enumerate(last["u_d"]))
