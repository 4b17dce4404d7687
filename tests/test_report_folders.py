"""``auvsync report`` of folders nobody should trust (auvsync_orchestrator.report.folder, .events, .page).

A real run's folder (case1_acoustic on the reference engine: CSV results, a packet log) is
copied and broken in one way per case; each case must end in exit 2 and one line on stderr
that names the file, never a traceback and never a page.  Then what a hostile folder may
hold but must not reach the page as markup or file bytes: a figure that is a link out of the
folder, a "PNG" that is not one, text that would end a ``<script>`` element; and a packet log
too long to draw whole, thinned to a page of bounded size.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.report.events import MAX_EVENTS
from auvsync_orchestrator.report.folder import MAX_DEPTH
from auvsync_orchestrator.report.page import script_json

STOP = 8.0


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """A case1_acoustic run on the reference engine, CSV results, no figures."""
    out = tmp_path_factory.mktemp("base") / "run"
    assert main(["run", "case1_acoustic", "--engine", "reference", "--stop-time", str(STOP), "--format", "csv", "--quiet",
                 "--out", str(out)]) == 0
    assert (out / "results.csv").is_file() and (out / "network_events.csv").is_file()
    return out


def _copy(base_run, tmp_path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(base_run, run, symlinks=True)
    return run


def _summary(run: Path, change) -> None:
    data = json.loads((run / "summary.json").read_text())
    change(data)
    (run / "summary.json").write_text(json.dumps(data))


def _results(run: Path, change) -> None:
    with open(run / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    change(rows)
    with open(run / "results.csv", "w", newline="") as f:
        csv.writer(f).writerows(rows)


def _set_cell(column: str, row: int, value: str):
    def change(rows):
        rows[row][rows[0].index(column)] = value
    return change


def _parquet_with_a_corrupt_part(run: Path) -> None:
    import pandas as pd

    frame = pd.read_csv(run / "results.csv")
    (run / "results.csv").unlink()
    (run / "results.parquet").mkdir()
    frame.to_parquet(run / "results.parquet" / "part-00000.parquet")
    (run / "results.parquet" / "part-00001.parquet").write_bytes(b"PAR1 this is no parquet part")
    (run / "results.parquet" / "part-00000.parquet").write_bytes(b"\x00" * 64)


def _events(run: Path, line: str) -> None:
    with open(run / "network_events.csv", "a") as f:
        f.write(line + "\n")


#: (case, how the folder is broken, what the one line must say)
MALFORMED = [
    ("nan in the results", lambda r: _results(r, _set_cell("auv1.x", 40, "nan")), r"results\.csv: auv1\.x is not finite at row 39"),
    ("inf in the results", lambda r: _results(r, _set_cell("auv2.psi", 3, "inf")), r"auv2\.psi is not finite at row 2"),
    ("-inf at the first row", lambda r: _results(r, _set_cell("time", 1, "-inf")), r"time is not finite at row 0"),
    ("time goes backwards", lambda r: _results(r, _set_cell("time", 50, "0.1")), r"time goes backwards at row 49"),
    ("final of the wrong type", lambda r: _summary(r, lambda d: d.update(final=[1, 2])), r"final must be a table, got a JSON list"),
    ("final a number", lambda r: _summary(r, lambda d: d.update(final=3)), r"final must be a table, got a JSON int"),
    ("vehicles a string", lambda r: _summary(r, lambda d: d.update(vehicles="auv1")), r"vehicles must be a non-empty list of names"),
    ("vehicles of numbers", lambda r: _summary(r, lambda d: d.update(vehicles=[1, 2])), r"vehicles must be a non-empty list of names"),
    ("vehicles repeated", lambda r: _summary(r, lambda d: d.update(vehicles=["auv1", "auv1"])), r"vehicles must be distinct names"),
    ("vehicles the results lack", lambda r: _summary(r, lambda d: d.update(vehicles=["auv1", "ghost"])),
     r"results\.csv: no column ghost\.x .*do not hold the vehicles"),
    ("status a number", lambda r: _summary(r, lambda d: d.update(status=1)), r"status must be text, got a JSON int"),
    ("stop_time text", lambda r: _summary(r, lambda d: d.update(stop_time="8")), r"stop_time must be a number, got a JSON str"),
    ("summary a list", lambda r: (r / "summary.json").write_text("[1, 2]"), r"a JSON list, not an object"),
    ("summary nested deeply", lambda r: _summary(r, lambda d: d.update(final={"x": json.loads("[" * 40 + "]" * 40)})),
     rf"nested deeper than {MAX_DEPTH} levels"),
    ("summary nested past the stack", lambda r: (r / "summary.json").write_text('{"status": "completed", "x": ' + "[" * 200000 + "]" * 200000 + "}"),
     rf"nested deeper than {MAX_DEPTH} levels"),
    ("an integer of 5000 digits", lambda r: (r / "summary.json").write_text('{"status": "completed", "x": ' + "9" * 5000 + "}"),
     r"summary\.json: not a run's summary \("),
    ("summary not UTF-8", lambda r: (r / "summary.json").write_bytes(b'{"status": "\xff"}'), r"summary\.json: not a run's summary \("),
    ("an empty results.csv", lambda r: (r / "results.csv").write_text(""), r"results\.csv: not readable as a run's results"),
    ("results.csv of text", lambda r: _results(r, _set_cell("auv1.y", 5, "north")), r"results\.csv: not readable as a run's results"),
    ("a corrupt Parquet part", _parquet_with_a_corrupt_part, r"results\.parquet: not readable as a run's results"),
    ("a packet from vehicle 9", lambda r: _events(r, "1.0,delivered,9,1,0.5"), r"network_events\.csv: line \d+: sender '9' is not a vehicle"),
    ("a packet at time nan", lambda r: _events(r, "nan,delivered,1,2,0.5"), r"network_events\.csv: line \d+: time 'nan' is not a finite"),
    ("a short packet row", lambda r: _events(r, "1.0,delivered"), r"network_events\.csv: line \d+: 2 fields"),
    ("another log's header", lambda r: (r / "network_events.csv").write_text("a,b\n1,2\n"), r"not the packet log's header"),
    ("summary.json a link out", lambda r: ((r / "summary.json").unlink(), (r / "summary.json").symlink_to(r.parent / "elsewhere.json"),
                                           (r.parent / "elsewhere.json").write_text("{}")), r"summary\.json: a link out of the run's folder"),
    ("results.csv a link out", lambda r: (shutil.move(r / "results.csv", r.parent / "x.csv"), (r / "results.csv").symlink_to(r.parent / "x.csv")),
     r"results\.csv: a link out of the run's folder"),
]


@pytest.mark.parametrize("case, breaks, says", MALFORMED, ids=[c[0] for c in MALFORMED])
def test_a_malformed_run_folder_is_one_line_and_exit_2(base_run, tmp_path, capsys, case, breaks, says):
    run = _copy(base_run, tmp_path)
    breaks(run)
    assert main(["report", str(run)]) == 2, case
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("auvsync: error: report: ") and re.search(says, err), err
    assert not (run / "report.html").exists()


def test_a_malformed_folder_gives_one_line_from_a_real_process(base_run, tmp_path):
    run = _copy(base_run, tmp_path)
    _summary(run, lambda d: d.update(final="x"))
    proc = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", "report", str(run)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == "" and proc.stderr.count("\n") == 1, proc.stderr


def test_a_stopped_run_is_reported_up_to_its_last_finite_row(base_run, tmp_path):
    run = _copy(base_run, tmp_path)
    _summary(run, lambda d: d.update(status="failed"))
    _results(run, lambda rows: [row.__setitem__(rows[0].index("auv1.x"), "nan") for row in rows[301:]])
    assert main(["report", str(run)]) == 0
    page = (run / "report.html").read_text()
    assert "The run stopped (failed) with auv1.x not finite from t = 3 s: the page shows its first 300 recorded rows." in page
    data = json.loads(re.search(r'<script type="application/json" id="run-data">(.*?)</script>', page, re.S).group(1))
    assert len(data["t"]) == 300 and abs(data["t"][-1] - 2.99) < 1e-9


def test_a_figure_that_links_out_of_the_folder_or_is_no_png_is_left_out(base_run, tmp_path):
    run = _copy(base_run, tmp_path)
    secret = tmp_path / "secret"
    secret.write_bytes(b"\x89PNG\r\n\x1a\n" + b"root:$6$SECRET-HASH:19000:0:99999:7:::")
    (run / "a.png").symlink_to(secret)
    (run / "b.png").write_bytes(b"<svg onload=alert(1)>")
    (run / "c.gif").mkdir()
    (run / "own.png").write_bytes(secret.read_bytes())  # the folder's own file, a PNG by its first bytes: inlined
    assert main(["report", str(run)]) == 0
    page = (run / "report.html").read_text()
    import base64

    inlined = [base64.b64decode(m) for m in re.findall(r"src='data:image/(?:png|gif);base64,([A-Za-z0-9+/=]+)'", page)]
    assert sum(b"SECRET-HASH" in data for data in inlined) == 1  # own.png, never the link's target a second time
    assert "a.png: left out (a symbolic link (only the folder&#x27;s own files are read))." in page
    assert "b.png: left out (not a PNG image)." in page and "c.gif: left out (not a regular file)." in page
    assert "onload=alert" not in page


def test_the_embedded_json_cannot_end_its_script_element():
    nasty = "</script><!--<script>&\u2028\u2029>"
    text = script_json({"name": nasty})
    assert not re.search(r"[<>&\u2028\u2029]", text)
    assert json.loads(text) == {"name": nasty}


def test_a_long_packet_log_is_thinned_to_a_page_of_bounded_size(base_run, tmp_path):
    run = _copy(base_run, tmp_path)
    total = 6 * MAX_EVENTS + 7
    with open(run / "network_events.csv", "w") as f:
        f.write("time,event,sender,receiver,stamp\n")
        for k in range(total):
            t = STOP * k / total
            f.write(f"{t + 0.5:.6f},delivered,{1 + k % 2},{2 - k % 2},{t:.6f}\n")
    assert main(["report", str(run)]) == 0
    page = (run / "report.html").read_text()
    data = json.loads(re.search(r'<script type="application/json" id="run-data">(.*?)</script>', page, re.S).group(1))
    assert MAX_EVENTS / 2 < len(data["packets"]) <= MAX_EVENTS
    assert f"The packet log holds {total} events, more than a page draws: one in 8 is drawn ({len(data['packets'])})" in page
    # spread over the whole log, not its start
    assert data["packets"][0][0] < 0.01 and data["packets"][-1][0] > STOP - 0.01
    assert len(page.encode()) < 8 << 20  # the figures made for the page and the replay: far below the 215 MB of the whole log
