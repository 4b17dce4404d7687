"""The example notebook docs/notebooks/sync_vs_tdma.ipynb, executed as a reader would run it (nbclient).

It runs in a kernel of this interpreter (ipykernel), in a temporary folder (its
runs go to ./runs/ there), so that the notebook cannot rot: every cell must
run, and what it finds must be what the science says.  The numbers are read
from the JSON its last cell prints (tagged ``numbers``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "notebooks" / "sync_vs_tdma.ipynb"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    from jupyter_client.kernelspec import NATIVE_KERNEL_NAME

    folder = tmp_path_factory.mktemp("notebook")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # the native kernel of ipykernel: this interpreter (sys.executable), so the venv's auvsync
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name=NATIVE_KERNEL_NAME, resources={"metadata": {"path": str(folder)}})
    client.execute()
    return nb, folder


def _outputs(cell) -> list:
    return list(cell.get("outputs", []))


def test_every_cell_runs_without_an_error(executed):
    nb, folder = executed
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.execution_count for c in code)
    assert not [o for c in code for o in _outputs(c) if o.output_type == "error"]
    assert not [o for c in code for o in _outputs(c) if o.output_type == "stream" and o.name == "stderr" and "Traceback" in o.text]
    assert sorted(p.name for p in (folder / "runs").iterdir()) == ["slot-10", "slot-12", "slot-4.5", "slot-6", "slot-8"]


def test_it_shows_a_table_and_figures(executed):
    nb, _ = executed
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in _outputs(c)]
    tables = [o for o in outputs if "text/html" in o.get("data", {}) and "sync error at 150 s" in o["data"]["text/html"]]
    assert len(tables) == 1 and tables[0]["data"]["text/html"].count("<tr>") >= 6  # a header and the 5 slots
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(figures) == 2
    refused = [o.text for o in outputs if o.output_type == "stream" and "refused:" in o.text]
    assert refused and "network.slot: 4 s cannot hold one packet" in refused[0]


def _numbers(nb) -> dict:
    cell = next(c for c in nb.cells if "numbers" in c.metadata.get("tags", []))
    text = "".join(o.text for o in _outputs(cell) if o.output_type == "stream" and o.name == "stdout")
    return {float(slot): row for slot, row in json.loads(text.strip().splitlines()[-1]).items()}


def test_the_sync_error_grows_with_the_slot(executed):
    """Older information, slower agreement: the age grows with every longer slot; the error (its tail RMS, and at
    t = 150 s) grows over the range of slots, not at every step of it (one realisation of the 20 % losses)."""
    table = _numbers(executed[0])
    slots = sorted(table)
    assert slots == [4.5, 6.0, 8.0, 10.0, 12.0]
    rms = [table[s]["sync error tail RMS [rad]"] for s in slots]
    assert min(rms[2:]) > 1.5 * rms[0] and rms[0] < rms[1] < rms[2], rms
    for key in ("age mean [s]",):
        values = [table[s][key] for s in slots]
        assert all(a < b for a, b in zip(values, values[1:])), (key, values)
    err = {s: table[s]["sync error at 150 s [rad]"] for s in slots}
    # the scale of this transient (4 circles, 5 m apart at the start, slot 4.5 s): a few hundredths of a rad
    assert 0.01 < err[4.5] < 0.04 and err[12.0] > 2 * err[4.5] and err[12.0] < 0.2
    for s in slots:
        row = table[s]
        assert row["cycle [s]"] == 4 * s
        # the mean age: about half a cycle plus the packet (3.2 s), longer with 20 % of the packets lost
        assert 0.5 * row["cycle [s]"] < row["age mean [s]"] < 1.5 * row["cycle [s]"], (s, row)  # (the oldest of two neighbours, 20 % of packets lost)
        assert 0.6 < row["delivery ratio"] < 1.0  # 20 % Bernoulli loss, over a few dozen packets (some lost in every run)
        assert row["predicted time constant [s]"] > 30

