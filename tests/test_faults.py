"""Injected faults, divergence, interrupts: the run reports where and when, and keeps what it computed.

The fault-injection FMU (``tests/faulty/auvsync_test_faulty.py``, built here
with pythonfmu) is added as an instance ``saboteur`` to the ``line`` scenario
(one vehicle and its controller); its output ``y`` is the time, so each row
of the partial results can be checked.  Each fault is injected at t = 1 s of
a 2 s run with h = 0.01 s.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from auvsync_orchestrator import cli
from auvsync_orchestrator.common.errors import CoSimulationError, DivergenceError, RunInterrupted
from auvsync_orchestrator.common.interrupts import stop_on_signals
from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.cosim.observers.divergence import DivergenceCheck
from auvsync_orchestrator.fmus.system import Instance

HERE = Path(__file__).resolve().parent
FAULTY = HERE / "faulty"
ROOT = HERE.parent
sys.path.insert(0, str(FAULTY))
import run_with_fault  # noqa: E402


@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("faulty")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(FAULTY / "auvsync_test_faulty.py"), "-d", str(out)],
                   check=True, cwd=out, capture_output=True)
    return out / "AuvsyncTestFaulty.fmu"


@pytest.fixture(scope="module")
def faulty_c_fmu(tmp_path_factory):
    """The C test FMU (tests/faulty/c): genuine fmi2Error and fmi2Fatal statuses, and a hang in native code."""
    out = tmp_path_factory.mktemp("faulty_c")
    binary = out / "binaries" / "linux64" / "AuvsyncTestFaultyC.so"
    binary.parent.mkdir(parents=True)
    subprocess.run(["cc", "-shared", "-fPIC", "-O1", "-fvisibility=hidden", "-o", str(binary), str(FAULTY / "c" / "auvsync_test_faulty_c.c")],
                   check=True, capture_output=True)
    fmu = out / "AuvsyncTestFaultyC.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(FAULTY / "c" / "modelDescription.xml", "modelDescription.xml")
        z.write(binary, "binaries/linux64/AuvsyncTestFaultyC.so")
    return fmu


def _results(out: Path):
    """The run's rows, whichever format it wrote (auvsync_orchestrator.results.store.load_results)."""
    from auvsync_orchestrator.results.store import load_results

    return load_results(out).to_records(index=False)


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


RUN = ["run", "line", "--stop-time", "2", "--step", "0.01", "--quiet"]

#: fault -> (words the message must hold, rows kept: t = 0 .. 1 s)
EXPECTED = {
    "error": ("fmi2Discard", "injected fault: doStep refuses"),
    "fatal": ("fmi2Fatal", "injected fault: fatal"),
    "raise": ("fmi2Fatal", "float division by zero"),
    "nan": ("saboteur: y became non-finite", "last finite value 0.99"),
    "raise_get": ("fmi2Fatal", "y cannot be read"),
    "inf_growth": ("saboteur: y reached 1e+100", "beyond 1e+09"),
}


#: the C FMU's faults: genuine fmi2Error / fmi2Fatal statuses
EXPECTED_C = {
    "error": ("fmi2Error", "injected fault: doStep returns fmi2Error"),
    "fatal": ("fmi2Fatal", "injected fault: doStep returns fmi2Fatal"),
    "get_error": ("fmi2GetReal of the recorded outputs y failed (fmi2Error)", "y cannot be read"),
    "nan": ("saboteur: y became non-finite", "last finite value 0.99"),
}
CASES = [("py", f, loop) for f in EXPECTED for loop in ("c-loop", "python-loop")] + [("c", f, "c-loop") for f in EXPECTED_C]


@pytest.mark.parametrize("lang, fault, loop", CASES, ids=[f"{lang}-{f}-{loop}" for lang, f, loop in CASES])
def test_injected_fault_is_reported_with_instance_and_time_and_results_are_kept(lang, fault, loop, faulty_fmu, faulty_c_fmu, fmu_dir,
                                                                                tmp_path, monkeypatch, capsys):
    """With the master's C stepping loop (auvsync_orchestrator.cosim.native) and with its Python loop: the same report and rows."""
    from auvsync_orchestrator import run
    from auvsync_orchestrator.cosim import native

    monkeypatch.setattr(run, "system", run.system)  # restored after the test
    if loop == "python-loop":
        monkeypatch.setattr(native, "_loaded", {"fn": None})
    else:
        assert native.load() is not None, native.why_not()
    run_with_fault.add_saboteur(faulty_fmu if lang == "py" else faulty_c_fmu, fault, 1.0)
    code = cli.main(RUN + ["--out", str(tmp_path), "--fmus", str(fmu_dir)])
    err = capsys.readouterr().err
    assert code == 1, err
    first = err.splitlines()[0]
    assert "saboteur" in first and "t = 1 s" in first, first
    for words in (EXPECTED if lang == "py" else EXPECTED_C)[fault]:
        assert words in first, first
    if "doStep" in first:
        assert "(at t = 1 s)" not in first, first  # the time is said once
    data = _results(tmp_path)
    # every row from t = 0 to the fault at t = 1 s, and no more (reading y fails at t = 1 s: that row is not there)
    rows = 100 if fault in ("raise_get", "get_error") else 101
    assert len(data) == rows and np.allclose(data["time"], 0.01 * np.arange(rows))
    assert np.allclose(data["saboteur.y"][:100], data["time"][:100])  # the ramp y = t, untouched up to the fault
    assert np.isfinite(data["auv1.x"]).all() and data["auv1.x"][-1] > 0.5  # the vehicle moved on for 1 s at ~1 m/s
    summary = _summary(tmp_path)
    assert summary["status"] == "failed"
    assert summary["error"]["instance"] == "saboteur"
    assert summary["error"]["time"] == pytest.approx(1.0)
    assert summary["time_reached"] == pytest.approx(0.01 * (rows - 1)) and summary["rows"] == rows
    if fault in ("nan", "inf_growth"):
        assert summary["error"]["kind"] == "divergence" and summary["error"]["variable"] == "y"


@pytest.mark.parametrize("loop", ["c-loop", "python-loop"])
def test_hung_fmu_call_is_ended_by_the_watchdog(loop, faulty_fmu, fmu_dir, tmp_path, monkeypatch, capsys):
    """The watchdog samples the C loop's marks (auvsync_orchestrator.cosim.calls.CallMark), or the Python loop's slot."""
    from auvsync_orchestrator import run
    from auvsync_orchestrator.cosim import native

    monkeypatch.setattr(run, "system", run.system)
    if loop == "python-loop":
        monkeypatch.setattr(native, "_loaded", {"fn": None})
    run_with_fault.add_saboteur(faulty_fmu, "hang", 1.0)
    t0 = time.monotonic()
    code = cli.main(RUN + ["--out", str(tmp_path), "--fmus", str(fmu_dir), "--fmu-timeout", "1"])
    took = time.monotonic() - t0
    err = capsys.readouterr().err
    assert code == 1, err
    assert "FMU instance 'saboteur'" in err and "doStep at t = 1 s did not return within --fmu-timeout 1 s" in err
    assert took < 30.0  # the hang is an hour long
    data = _results(tmp_path)
    assert len(data) == 101 and np.allclose(data["saboteur.y"], data["time"])
    summary = _summary(tmp_path)
    assert summary["status"] == "failed" and summary["error"]["kind"] == "timeout" and summary["error"]["instance"] == "saboteur"


@pytest.mark.parametrize("lang, loop", [("py", "1"), ("c", "1"), ("py", "0")], ids=["py-c-loop", "c-c-loop", "py-python-loop"])
def test_native_hang_ends_the_process_after_writing_the_results(lang, loop, faulty_fmu, faulty_c_fmu, fmu_dir, tmp_path):
    """A call blocked in C code that no signal interrupts: the watchdog writes the files (with the C loop, the rows
    of the block it hangs in too) and ends the process."""
    fmu = faulty_fmu if lang == "py" else faulty_c_fmu
    cmd = [sys.executable, str(FAULTY / "run_with_fault.py"), str(fmu), "hang_native", "1.0", "--",
           *RUN, "--out", str(tmp_path), "--fmus", str(fmu_dir), "--fmu-timeout", "1"]
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT, env={**os.environ, "AUVSYNC_C_LOOP": loop})
    took = time.monotonic() - t0
    assert done.returncode == 1, done.stderr
    assert "saboteur" in done.stderr and "t = 1 s" in done.stderr and "did not return" in done.stderr
    assert took < 60.0
    data = _results(tmp_path)
    assert len(data) == 101 and np.allclose(data["saboteur.y"], data["time"])
    summary = _summary(tmp_path)
    assert summary["status"] == "failed" and summary["error"]["kind"] == "timeout"


class _TerminalRun:
    """A run whose stderr is a pseudo-terminal, where the progress bar is drawn (it is on a terminal only)."""

    def __init__(self, cmd, env=None):
        import pty

        self.fd, tty = pty.openpty()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=tty, cwd=ROOT, env=env)
        os.close(tty)
        self.err = b""

    def _read(self, wait=0.5) -> bool:
        """Read what is there within ``wait`` s; False once the run closed its end."""
        import select

        if not select.select([self.fd], [], [], wait)[0]:
            return True
        try:
            chunk = os.read(self.fd, 4096)
        except OSError:  # EIO: the run closed its end
            chunk = b""
        self.err += chunk
        return bool(chunk)

    def wait_for_progress(self, timeout=120.0, percent=0.0):
        """Return once the bar is on stderr (so the run is stepping, not still loading) and shows at least
        ``percent`` of the run done, or the run ended (a loaded machine can take seconds from the first bar
        to the first rows)."""
        import re

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self._read(0.1):
            done = re.findall(rb"\r\[[#.]*\] +([0-9.]+) %", self.err)
            if done and float(done[-1]) >= percent:
                break

    def communicate(self, timeout=60.0) -> str:
        """Wait for the end of the run, reading as it goes; all it wrote on stderr."""
        deadline = time.monotonic() + timeout
        while self._read() and time.monotonic() < deadline:
            pass
        self.proc.wait(timeout=max(deadline - time.monotonic(), 1.0))
        os.close(self.fd)
        return self.err.decode(errors="replace")


@pytest.mark.parametrize("sig, code, engine", [(signal.SIGINT, 130, "cosim"), (signal.SIGTERM, 143, "cosim"), (signal.SIGINT, 130, "reference")])
def test_signal_stops_a_real_run_and_keeps_the_results(sig, code, engine, fmu_dir, tmp_path):
    cmd = [sys.executable, "-m", "auvsync_orchestrator", "run", "case1", "--out", str(tmp_path), "--engine", engine]
    cmd += ["--fmus", str(fmu_dir)] if engine == "cosim" else []  # (run refuses --fmus with the reference engine)
    run = _TerminalRun(cmd)
    run.wait_for_progress(percent=1.0)  # 4.5 s of case1 stepped: hundreds of rows (under load the first bar came 9 rows in)
    assert run.proc.poll() is None, run.communicate()
    run.proc.send_signal(sig)
    err = run.communicate(timeout=60)
    assert run.proc.returncode == code, err
    assert f"interrupted by {sig.name}" in err and "run failed" not in err and "Fatal py exception" not in err
    data = _results(tmp_path)
    summary = _summary(tmp_path)
    assert summary["status"] == "interrupted" and summary["signal"] == sig.name
    assert len(data) == summary["rows"] > 10
    assert summary["time_reached"] == pytest.approx(data["time"][-1])
    assert 0.0 < summary["time_reached"] < 450.0
    assert np.isfinite(data["auv1.u"]).all()


def test_interrupt_in_process_stops_at_the_step_and_carries_the_partial_results(fmu_dir):
    """A signal during the run (here raised by the run's own progress callback) ends it at that step."""
    fmus = {"vehicle": fmu_dir / "AuvsyncVehicle.fmu"}
    sim = CoSimulation([Instance("veh", fmus["vehicle"])], [], {f"veh.{n}": 0.0 for n in ("F", "Gamma", "F_dot", "Gamma_dot", "current_x", "current_y")})

    def progress(done, total):
        if done > 100:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(RunInterrupted) as info:
        sim.run(10.0, 0.01, progress=progress)
    err = info.value
    assert err.exit_code == 130 and err.partial is not None
    assert 100 < len(err.partial.time) < 300 and err.time == pytest.approx(err.partial.time[-1])
    # the default handler is back: a SIGINT now raises KeyboardInterrupt again
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_second_signal_forces_the_stop():
    with stop_on_signals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.signum == signal.SIGTERM
        with pytest.raises(BaseException) as info:
            os.kill(os.getpid(), signal.SIGTERM)
        assert type(info.value).__name__ == "ForcedStop"


def test_divergence_from_too_large_gains_names_the_quantity(fmu_dir, tmp_path, capsys):
    """The issue's case: k3 = k4 = 5000 at h = 0.01 s."""
    text = (ROOT / "orchestrator" / "scenario" / "builtin" / "case1.toml").read_text()
    text = text.replace("k3 = 2.0", "k3 = 5000.0").replace("k4 = 1.0", "k4 = 5000.0")
    path = tmp_path / "diverge.toml"
    path.write_text(text)
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--fmus", str(fmu_dir), "--stop-time", "1", "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    first = err.splitlines()[0]
    assert "auv1_ctrl: F reached" in first and "the step size (h = 0.01 s) may be too large for these gains" in first
    assert "math domain error" not in first and "Fatal py exception" not in first
    summary = _summary(tmp_path / "out")
    assert summary["status"] == "failed" and summary["error"]["kind"] == "divergence"
    assert summary["error"]["variable"] == "F" and summary["error"]["time"] == pytest.approx(0.01)


def test_divergence_check_finds_the_culprit_and_its_last_finite_value():
    names = ["a.p", "b.q", "b.r"]
    rows = np.array([[1.0, 2.0, 3.0], [1.0, 3.2e150, 3.0], [1.0, math.inf, 3.0]])
    check = DivergenceCheck(names, 0.01, limit=1e200)
    check(0.0, rows[0])
    check(0.01, rows[1])  # 3.2e150 is below this limit (its square overflows the fast bound: the scan clears it)
    with pytest.raises(DivergenceError, match=r"b: q became non-finite \(inf\) at t = 0.02 s \(last finite value 3.2e\+150 at t = 0.01 s\)"):
        check(0.02, rows[2])
    # many large values whose squares add up past the bound are no divergence
    wide = np.full(400, 0.9e9)
    DivergenceCheck([f"x.v{i}" for i in range(400)], 0.01)(0.0, wide)
    with pytest.raises(DivergenceError, match="x: v7 reached 2e"):
        wide[7] = 2e9
        DivergenceCheck([f"x.v{i}" for i in range(400)], 0.01)(0.0, wide)
    # what an FMU failure after a blow-up is told: the output that grew, from the first row to the last
    grow = DivergenceCheck(["a.p", "a.q"], 0.01)
    grow(0.0, np.array([1.0, 1.0]))
    grow(0.5, np.array([1.0, 5e8]))
    assert "a: q had grown to 5e+08 at t = 0.5 s from 1 at t = 0 s" in grow.growth_hint()


def test_vehicle_slave_names_the_non_finite_quantity():
    from pythonfmu.fmi2slave import Fmi2Slave  # noqa: F401  (the slave classes need pythonfmu)

    from auvsync_vehicle_fmu.slave import AuvsyncVehicle

    slave = AuvsyncVehicle(instance_name="auv9")
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.do_step(0.0, 0.01)
    slave.psi = math.inf
    assert re.match(r"auv9: integrating the state over \[0.01, 0.02\] s at t = 0.01 s failed; non-finite: psi = inf",
                    _refused_step(slave, 0.01, 0.01))
    slave.psi = 0.0
    slave.F = 1e300
    assert re.search(r"non-finite:.*largest: F = 1e\+300.*diverged", _refused_step(slave, 0.01, 0.01))


def _refused_step(slave, t, h) -> str:
    """do_step refuses (False) and logs one Error, its message returned (auvsync_fmu_support.declare.guard: not a raise,
    which pythonfmu would make Fatal for every instance)."""
    from pythonfmu.enums import Fmi2Status

    slave.log_queue.clear()
    assert slave.do_step(t, h) is False
    (message,) = [m.msg for m in slave.log_queue if m.status == Fmi2Status.error]
    return message


def test_controller_slave_names_the_non_finite_input():
    from auvsync_controller_fmu.slave import AuvsyncController

    slave = AuvsyncController(instance_name="auv9_ctrl")
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.u = math.nan
    slave._dirty = True
    assert re.match(r"auv9_ctrl: the control law .*non-finite: u = nan", _refused_step(slave, 0.0, 0.01))


def test_failure_before_any_row_still_writes_a_summary(fmu_dir, tmp_path):
    """An FMU that fails while initialising: no results, but a summary that says why."""
    from auvsync_orchestrator.run import RunSettings, run_scenario
    from auvsync_orchestrator.scenario import load_scenario

    broken = tmp_path / "fmus"
    broken.mkdir()
    for f in fmu_dir.glob("*.fmu"):  # (the FMI 3 builds of other tests sit in its fmi3/ subfolder)
        (broken / f.name).write_bytes(f.read_bytes())
    scenario = load_scenario("line")
    from auvsync_orchestrator.fmus import system

    real = system.vehicle_parameters

    def bad(scenario, spec):
        values = real(scenario, spec)
        values["max_substep"] = -1.0  # the vehicle refuses it when initialising
        return values

    system.vehicle_parameters = bad
    try:
        with pytest.raises(CoSimulationError, match="max_substep must be > 0") as info:
            run_scenario(scenario, RunSettings(stop_time=0.1), tmp_path / "out", broken)
        sim_fail = info.value
    finally:
        system.vehicle_parameters = real
    assert sim_fail.partial is None and sim_fail.instance == "auv1"
    summary = _summary(tmp_path / "out")
    assert summary["status"] == "failed" and summary["rows"] == 0 and summary["time_reached"] is None
    assert not (tmp_path / "out" / "results.csv").exists() and not (tmp_path / "out" / "results.parquet").exists()


def test_second_interrupt_ends_a_hung_call_as_an_interrupt(faulty_fmu):
    """No watchdog: the first SIGINT waits for the step, the second ends the hung call; the run is 'interrupted', not failed."""
    import threading

    sim = CoSimulation([Instance("hung", faulty_fmu, {"fault": run_with_fault.FAULTS.index("hang"), "fault_time": 0.5})], [])

    def interrupt_twice():
        time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_twice, daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(RunInterrupted) as info:
        sim.run(2.0, 0.01)
    assert time.monotonic() - t0 < 30.0
    err = info.value
    assert err.signum == signal.SIGINT and err.exit_code == 130
    assert len(err.partial.time) == 51 and err.partial.time[-1] == pytest.approx(0.5)  # every row before the hang
    assert np.allclose(err.partial.column("hung.y"), err.partial.time)


def test_sync_slave_names_the_non_finite_input():
    from auvsync_sync_fmu.slave import AuvsyncSync

    slave = AuvsyncSync(instance_name="sync")
    for i in range(1, 5):
        setattr(slave, f"rho_{i}", 1.0)
        setattr(slave, f"u_min_{i}", 0.5)
        setattr(slave, f"u_max_{i}", 1.5)
    slave.a_1_2 = slave.a_2_3 = slave.a_3_4 = 1.0
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.do_step(0.0, 0.01)
    slave.xi_3 = math.nan
    slave._dirty = True
    assert re.match(r"sync: the consensus speed command .*at t = 0.01 s failed; non-finite: xi_3 = nan", _refused_step(slave, 0.01, 0.01))


def test_watchdog_names_the_python_fmu_hung_while_values_are_exchanged(faulty_fmu):
    sim = CoSimulation([Instance("hungget", faulty_fmu, {"fault": run_with_fault.FAULTS.index("hang_get"), "fault_time": 0.5})], [])
    with pytest.raises(CoSimulationError) as info:
        sim.run(2.0, 0.01, fmu_timeout=0.5)
    err = info.value
    assert type(err).__name__ == "FmuTimeoutError" and err.instance == "hungget" and err.time == pytest.approx(0.5)
    assert "FMU instance 'hungget' (AuvsyncTestFaulty): fmi2GetReal/fmi2SetReal (the exchange of values) at t = 0.5 s did not return" in str(err)
    assert len(err.partial.time) == 50 and err.partial.time[-1] == pytest.approx(0.49)
