"""``auvsync report RUN_DIR`` (auvsync_orchestrator.report): the page's content, its offline self-containment, and a real browser.

The browser is Debian's headless Chromium (/usr/bin/chromium) driven by Selenium
through Debian's chromium-driver (/usr/bin/chromedriver), both named explicitly
(``make system-deps`` installs them, as root; the fixture is tests/conftest.py's); Selenium Manager, which would
download a driver or a browser, is made to fail if anything calls it.  The test
reads what the page draws back from the DOM (the SVG's attributes, through the
transform the page states on the SVG) and compares it with the run's results.
"""

import csv
import json
import math
import re
import time

import numpy as np
import pytest

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.results import load_results

#: stop time of the networked run [s]: auv1's first packet is on the air 0-3.2 s, none at 4 s (TDMA slots of 5 s)
STOP = 8.0


@pytest.fixture(scope="module")
def networked(fmu_dir, tmp_path_factory):
    """A short case1_acoustic run without --plot, and its report."""
    out = tmp_path_factory.mktemp("acoustic")
    assert main(["run", "case1_acoustic", "--stop-time", str(STOP), "--quiet", "--out", str(out), "--fmus", str(fmu_dir)]) == 0
    assert main(["report", str(out)]) == 0
    return out


def _flights(run_dir):
    """(t_sent, t_end, sender, receiver) of every reception in the run's network_events.csv (1-based there, 0-based here)."""
    with open(run_dir / "network_events.csv", newline="") as f:
        return [(float(r["stamp"]), float(r["time"]), int(r["sender"]) - 1, int(r["receiver"]) - 1)
                for r in csv.DictReader(f) if r["event"] != "sent"]


def test_report_is_one_offline_file_with_the_summary_figures_and_slider(networked):
    text = (networked / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", text, re.I)  # no external script, style, image, link
    assert not re.search(r"https?://", text)  # (nor any address at all: the SVG is made without its namespace URI)
    assert "<link" not in text and "@import" not in text and "url(" not in text
    assert re.search(r'<input id="time-slider" type="range"', text) and '<button id="play"' in text
    summary = json.loads((networked / "summary.json").read_text())
    # the summary's tables: the network block's numbers as the summary has them
    assert f"<th>delivery_ratio</th><td>{summary['network']['delivery_ratio']:.6g}</td>" in text
    assert f"<th>transmissions_total</th><td>{summary['network']['transmissions_total']}</td>" in text
    # no --plot: the figures made for the page, each a PNG inlined
    assert "made without --plot" in text
    for name in ("trajectories.png", "sync_errors.png", "network_timeline.png", "network_sync.png"):
        assert re.search(rf"<img alt='{re.escape(name)}' src='data:image/png;base64,[A-Za-z0-9+/=]{{1000,}}'>", text)
    data = json.loads(re.search(r'<script type="application/json" id="run-data">(.*?)</script>', text, re.S).group(1))
    assert len(data["t"]) == int(STOP / 0.01) + 1 and [v["name"] for v in data["vehicles"]] == summary["vehicles"]
    assert len(data["packets"]) == len(_flights(networked))


def test_report_of_a_folder_that_is_not_a_run_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert f"report: {tmp_path}: not a run folder (no summary.json" in capsys.readouterr().err
    (tmp_path / "summary.json").write_text("{not json")
    assert main(["report", str(tmp_path)]) == 2
    assert "summary.json: not a run's summary" in capsys.readouterr().err
    (tmp_path / "summary.json").write_text('{"campaign": 1}')
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run's summary (no status, scenario, vehicles)" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "missing: no such folder (it does not exist)" in capsys.readouterr().err
    assert not (tmp_path / "report.html").exists()


def test_report_of_a_run_without_results_says_there_is_nothing_to_replay(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "circle", "--engine", "reference", "--stop-time", "2", "--quiet", "--no-results-csv", "--plot", "--out", str(out)]) == 0
    assert main(["report", str(out), "--out", str(tmp_path / "page.html")]) == 0
    text = (tmp_path / "page.html").read_text(encoding="utf-8")
    assert "nothing to replay" in text and 'id="run-data"' not in text
    assert "<img alt='trajectories.png' src='data:image/png;base64," in text and "made without --plot" not in text


# --- in a browser -------------------------------------------------------------------------


# the browser fixture: tests/conftest.py (Debian's chromium through its chromium-driver)


def _goto(driver, frame: int) -> float:
    """Move the slider to ``frame`` as a user would (value, then the input event); returns the time the page says it shows."""
    driver.execute_script("const s = document.getElementById('time-slider'); s.value = arguments[0];"
                          "s.dispatchEvent(new Event('input', {bubbles: true}));", frame)
    svg = driver.find_element("id", "fleet")
    assert int(svg.get_attribute("data-frame")) == frame
    return float(svg.get_attribute("data-t"))


def _drawn(driver):
    """The world positions [m] and headings [rad] the page draws, from each vehicle's transform, inverted."""
    svg = driver.find_element("id", "fleet")
    xmin, ymin, scale, pad, height = (float(svg.get_attribute(a)) for a in ("data-xmin", "data-ymin", "data-scale", "data-pad", "height"))
    out = {}
    for poly in driver.find_elements("css selector", "polygon.vehicle"):
        m = re.fullmatch(r"translate\(([-\d.e]+) ([-\d.e]+)\) rotate\(([-\d.e]+)\)", poly.get_attribute("transform"))
        px, py, deg = map(float, m.groups())
        out[poly.get_attribute("data-name")] = (xmin + (px - pad) / scale, ymin + (height - pad - py) / scale, -math.radians(deg))
    return out, (xmin, ymin, scale, pad, height)


def _pixel(x, y, frame):
    xmin, ymin, scale, pad, height = frame
    return pad + (x - xmin) * scale, height - pad - (y - ymin) * scale


def test_the_page_draws_the_fleet_where_the_results_put_it(browser, networked):
    browser.get((networked / "report.html").as_uri())
    assert [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")] == []
    frames = load_results(networked)
    names = json.loads((networked / "summary.json").read_text())["vehicles"]
    times = frames["time"].to_numpy()
    for frame in (173, 612):
        t = _goto(browser, frame)
        row = int(np.argmin(np.abs(times - t)))
        assert abs(times[row] - t) < 1e-9
        assert browser.find_element("id", "clock").text == f"t = {t:.2f} s"
        drawn, _ = _drawn(browser)
        for n in names:
            x, y = frames[f"{n}.x"].to_numpy(), frames[f"{n}.y"].to_numpy()
            # a frame off by one would put the vehicle a row's travel away: the tolerance is a quarter of that
            travel = min(math.hypot(x[row + d] - x[row], y[row + d] - y[row]) for d in (-1, 1))
            assert travel > 4e-3  # (> 1 cm/s: the check can tell frames apart)
            assert math.hypot(drawn[n][0] - x[row], drawn[n][1] - y[row]) < travel / 4, (n, t)
            psi = frames[f"{n}.psi"].to_numpy()[row]
            assert abs(math.remainder(drawn[n][2] - psi, 2 * math.pi)) < 1e-3
    assert [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")] == []


def test_packets_are_lines_from_sender_to_receiver_while_in_flight(browser, networked):
    browser.get((networked / "report.html").as_uri())
    flights = _flights(networked)
    names = json.loads((networked / "summary.json").read_text())["vehicles"]
    data_t = np.array(browser.execute_script("return JSON.parse(document.getElementById('run-data').textContent).t;"))
    first = min(flights)  # auv1's first packet, on the air from t = 0
    for t_want in (0.5 * (first[0] + first[1]), 4.0):
        frame = int(np.argmin(np.abs(data_t - t_want)))
        t = _goto(browser, frame)
        flying = sorted((s, r) for t0, t1, s, r in flights if t0 <= t < t1)
        lines = browser.find_elements("css selector", "#packets line.packet")
        assert sorted((int(e.get_attribute("data-sender")), int(e.get_attribute("data-receiver"))) for e in lines) == flying
        drawn, transform = _drawn(browser)
        for e in lines:
            for end, who in (("1", int(e.get_attribute("data-sender"))), ("2", int(e.get_attribute("data-receiver")))):
                want = _pixel(*drawn[names[who]][:2], transform)
                got = (float(e.get_attribute(f"x{end}")), float(e.get_attribute(f"y{end}")))
                assert math.hypot(got[0] - want[0], got[1] - want[1]) < 0.02
        if t_want == 4.0:
            assert lines == []
        else:
            assert len(lines) >= 1
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []


def test_play_moves_the_fleet_on_and_stops(browser, networked):
    browser.get((networked / "report.html").as_uri())
    _goto(browser, 0)
    browser.find_element("id", "play").click()
    svg = browser.find_element("id", "fleet")
    deadline = time.monotonic() + 20
    while int(svg.get_attribute("data-frame")) == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert int(svg.get_attribute("data-frame")) > 0
    assert browser.find_element("id", "play").text == "Pause"
    browser.find_element("id", "play").click()
    assert browser.find_element("id", "play").text == "Play"
    stopped = int(svg.get_attribute("data-frame"))
    time.sleep(0.3)
    assert int(svg.get_attribute("data-frame")) == stopped


# --- a folder someone sent: nothing in it runs ----------------------------------------------

#: texts that would run script or end an element if they reached the page as markup; each sets window.__pwned
PAYLOADS = (
    'x"/><img src=x onerror="window.__pwned=\'img\'">',
    '<set attributeName="x" to="1" onbegin="window.__pwned=\'set\'"/>',
    '<animate attributeName="x" dur="1s" onbegin="window.__pwned=\'animate\'"/>',
    '<foreignObject><img src=x onerror="window.__pwned=\'foreign\'"></foreignObject>',
    "<!--<script>",
)
#: a vehicle's name that would swallow the rest of the page, or end the JSON's script element, if embedded as it is
NASTY_NAME = "<!--<script></script><img src=x onerror=window.__pwned=1>"


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """A case1_acoustic run (reference engine, CSV) whose packets' outcomes are the payloads and whose auv1 is NASTY_NAME."""
    out = tmp_path_factory.mktemp("hostile") / "run"
    assert main(["run", "case1_acoustic", "--engine", "reference", "--stop-time", str(STOP), "--format", "csv", "--quiet",
                 "--out", str(out)]) == 0
    with open(out / "network_events.csv", "w", newline="") as f:  # payload k on the air from k + 0.2 s to k + 1 s
        writer = csv.writer(f)
        writer.writerow(["time", "event", "sender", "receiver", "stamp"])
        for k, payload in enumerate(PAYLOADS):
            writer.writerows([[k + 0.2, "sent", 1 + k % 4, "", k + 0.2], [k + 1.0, payload, 1 + k % 4, 1 + (k + 1) % 4, k + 0.2]])
    with open(out / "results.csv", newline="") as f:
        table = list(csv.reader(f))
    table[0] = [NASTY_NAME + c[len("auv1"):] if c.startswith(("auv1.", "auv1_")) else c for c in table[0]]
    with open(out / "results.csv", "w", newline="") as f:
        csv.writer(f).writerows(table)
    summary = json.loads((out / "summary.json").read_text())
    summary["vehicles"] = [NASTY_NAME if v == "auv1" else v for v in summary["vehicles"]]
    (out / "summary.json").write_text(json.dumps(summary))
    (out / "stolen.png").symlink_to(out / "summary.json")  # a link (here to the folder's own file): still not read
    assert main(["report", str(out)]) == 0
    return out


def test_payloads_in_the_folder_do_not_run_and_do_not_break_the_page(browser, hostile):
    text = (hostile / "report.html").read_text(encoding="utf-8")
    for raw in PAYLOADS + (NASTY_NAME,):  # anywhere in the file, only escaped (as HTML text, or as JSON with \u003c...)
        assert raw not in text, raw
    assert "stolen.png: left out (a symbolic link" in text
    browser.get((hostile / "report.html").as_uri())
    assert browser.execute_script("return window.__pwned;") is None
    assert [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")] == []
    # the whole page is there: the replay draws, the summary and the figures follow it
    for section in ("replay", "summary", "figures"):
        assert browser.find_element("id", section).is_displayed()
    assert NASTY_NAME in browser.find_element("id", "legend").text
    assert NASTY_NAME in browser.find_element("id", "summary").text
    assert [e.get_attribute("data-name") for e in browser.find_elements("css selector", "polygon.vehicle")][0] == NASTY_NAME
    # every payload drawn as a packet in flight, its text in data-outcome, none of it as elements
    data_t = browser.execute_script("return JSON.parse(document.getElementById('run-data').textContent).t;")
    seen = set()
    for frame in range(0, len(data_t), 10):
        _goto(browser, frame)
        seen |= {e.get_attribute("data-outcome") for e in browser.find_elements("css selector", "#packets line.packet.other")}
    assert seen == set(PAYLOADS)
    for tag in ("img", "set", "animate", "foreignObject", "script"):
        assert browser.execute_script(f"return document.querySelectorAll('#fleet {tag}, #legend {tag}, #error-strip {tag}').length;") == 0
    assert browser.execute_script("return document.scripts.length;") == 2  # the page's own: its JSON and its replay
    assert "stolen.png: left out (a symbolic link" in browser.find_element("id", "figures").text  # the page's last section
    assert browser.execute_script("return window.__pwned;") is None


def test_the_content_security_policy_stops_markup_that_got_in_and_lets_the_page_run(browser, hostile, tmp_path):
    text = (hostile / "report.html").read_text(encoding="utf-8")
    policy = re.search(r'<meta http-equiv="Content-Security-Policy" content="([^"]+)">', text).group(1)
    assert "default-src &#x27;none&#x27;" in policy and "script-src &#x27;sha256-" in policy and "unsafe" not in policy
    # as if an escaping bug had let markup through: an inline handler and an inline script, both refused by the policy
    broken = text.replace("<main>", "<main><img id='probe' src='data:,x' onerror='window.__pwned=1'>"
                          "<script>window.__pwned=2</script>", 1)
    page = tmp_path / "broken.html"
    page.write_text(broken, encoding="utf-8")
    browser.get(page.as_uri())
    assert browser.execute_script("return window.__pwned;") is None
    assert int(browser.find_element("id", "fleet").get_attribute("data-frame")) == 0  # the page's own script drew frame 0
    blocked = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert any("Content Security Policy" in m for m in blocked), blocked
