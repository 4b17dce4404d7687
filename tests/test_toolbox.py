"""fmu-manipulation-toolbox 2.0 as a host: its checker on every FMU we write, its container of our FMUs run in fmpy.

* ``fmutool -check`` (XSD and semantic checks of the model description),
  fmpy's validator and ``auvsync validate``'s own checks on every FMU we
  write: the FMI 2 and FMI 3 builds and the container FMUs of
  ``auvsync export-fmu`` (FMI 2 and FMI 3); each with no problem.
* ``fmucontainer -sequential`` builds a container of the vehicle and
  controller FMUs of scenario ``line`` (wired from :func:`~auvsync_orchestrator.fmus.system.system`),
  which fmpy runs.  With the controller listed first, the toolbox's
  sequential mode (each FMU in turn: its inputs set from the latest
  outputs, then its step) moves the values in the order of our
  Gauss-Seidel master: the vehicle's motion agrees to 1e-9 (measured: 0.0
  over 5 s; the same FMUs, the same arithmetic, the same order of calls).
  An output that depends on an input set later in the same step (the
  controller's ``F``, ``Gamma``, ``y_e``, ...; the vehicle's ``F_applied``)
  is what the container records before that input is set: our value one
  step earlier, to 1e-9 (measured: 0.0).  The vehicle first gives another
  master (the toolbox warns that the vehicle is then initialised without
  its loop inputs): 1.4e-4 m off ours after 5 s; Jacobi is 0.27 m off, so
  the bound tells the masters apart.
* ``auvsync doctor`` looks inside that container: with
  ``AUVSYNC_FMU_PYTHON=/nonexistent`` both nested FMUs fail.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.fmus.doctor import examine, would_load
from auvsync_orchestrator.fmus.system import fmu_paths, system
from auvsync_orchestrator.fmus.validate import extra_problems
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario

BIN = Path(sys.executable).parent
STOP = 5.0  # [s] of scenario line in the container comparison


def _tool(name: str) -> str:
    path = BIN / name
    if not path.exists():
        pytest.fail(f"{path} is missing: install the test extra (pip install -e '.[test]')")
    return str(path)


def fmutool_check(fmu: Path) -> tuple[bool, str]:
    """(no problem, the checker's output) of ``fmutool -check`` on ``fmu``."""
    done = subprocess.run([_tool("fmutool"), "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=300,
                          cwd=fmu.parent)
    out = done.stdout + done.stderr
    clean = (done.returncode == 0 and "seems to be compliant with FMI-" in out and "No semantic error" in out
             and not any(line.startswith(("ERROR", "WARNING")) for line in out.splitlines()))
    return clean, out


@pytest.fixture(scope="module")
def written(fmi3_dir, tmp_path_factory):
    """Every FMU we write: the FMI 2 and FMI 3 builds and the FMI 2 and FMI 3 containers of case1."""
    out = tmp_path_factory.mktemp("written")
    for fmi in (2, 3):
        assert main(["export-fmu", "case1", str(out / f"Case1_fmi{fmi}.fmu"), "--fmi", str(fmi), "--fmus", str(fmi3_dir)]) == 0
    # the session fixtures' builds (other tests add fleet sizes of their own to the shared folder, on first use)
    fmi2 = [fmi3_dir / f"Auvsync{m}.fmu" for m in ("Vehicle", "Controller", "Sync3", "Sync4")]
    fmi3 = [fmi3_dir / "fmi3" / f"Auvsync{m}.fmu" for m in ("Vehicle", "Controller", "Sync4", "Sync256")]
    fmus = fmi2 + fmi3 + sorted(out.glob("*.fmu"))
    assert len(fmus) == 10 and all(p.is_file() for p in fmus), fmus
    return fmus


def test_every_fmu_we_write_passes_three_checkers(written):
    failures = []
    for fmu in written:
        ok, out = fmutool_check(fmu)
        if not ok:
            failures.append(f"fmutool {fmu.name}: {out[-800:]}")
        problems = list(validate_fmu(str(fmu))) + extra_problems(fmu)
        if problems:
            failures.append(f"fmpy/auvsync {fmu.name}: {problems[:3]}")
    assert not failures, "\n".join(failures)


def test_the_checker_finds_a_problem(fmu_dir, tmp_path):
    """The check of the test above can fail: a model description with an attribute FMI 2 does not have."""
    import zipfile

    bad = tmp_path / "Bad.fmu"
    with zipfile.ZipFile(fmu_dir / "AuvsyncVehicle.fmu") as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'causality="parameter"', b'causality="parameter" bogus="1"', 1)
            dst.writestr(info, data)
    ok, out = fmutool_check(bad)
    assert not ok and "bogus" in out


def toolbox_container(scenario, fmu_dir: Path, folder: Path, first: str) -> Path:
    """The toolbox's sequential container of ``scenario``'s vehicle and controller, ``first`` (an instance) listed first."""
    fmus = fmu_paths(fmu_dir, None)
    instances, connections, fixed, _ = system(scenario, fmus)
    by = {inst.name: inst for inst in instances}
    folder.mkdir(parents=True)
    for inst in instances:
        shutil.copy(inst.fmu, folder / inst.fmu.name)
    rows = ["rule;from_fmu;from_port;to_fmu;to_port"]
    rows += [f"FMU;{by[name].fmu.name};;;" for name in [first] + [n for n in by if n != first]]
    for c in connections:
        (si, sv), (ti, tv) = c.source.split("."), c.target.split(".")
        rows.append(f"LINK;{by[si].fmu.name};{sv};{by[ti].fmu.name};{tv}")
    for inst in instances:
        assert not any(";" in str(value) for value in inst.parameters.values())  # the CSV's separator
        rows += [f"START;{inst.fmu.name};{name};{value};" for name, value in inst.parameters.items()]
    for ref, value in fixed.items():
        name, var = ref.split(".")
        rows.append(f"START;{by[name].fmu.name};{var};{value};")
    for inst in instances:  # every output as <instance>.<variable>, the names of our results
        rows += [f"OUTPUT;{inst.fmu.name};{v.name};;{inst.name}.{v.name}"
                 for v in read_model_description(str(inst.fmu)).modelVariables if v.causality == "output"]
    (folder / "line.csv").write_text("\n".join(rows) + "\n")
    step = scenario.experiment.step_size
    done = subprocess.run([_tool("fmucontainer"), "-container", f"line.csv:{step!r}", "-fmu-directory", str(folder),
                           "-sequential"], capture_output=True, text=True, timeout=300, cwd=folder)
    assert done.returncode == 0 and (folder / "line.fmu").is_file(), (done.stdout + done.stderr)[-2000:]
    return folder / "line.fmu"


def _worst(res, ours, columns) -> float:
    names = list(ours.names)
    assert len(res) == ours.values.shape[0]
    return max(float(np.max(np.abs(res[c] - ours.values[:, names.index(c)]))) for c in columns)


def test_a_toolbox_container_runs_in_fmpy_as_our_gauss_seidel_master(fmu_dir, tmp_path):
    sc = load_scenario("line")
    h = sc.experiment.step_size
    fmu = toolbox_container(sc, fmu_dir, tmp_path / "ctrl_first", first="auv1_ctrl")
    ok, out = fmutool_check(fmu)
    assert ok, out[-1500:]
    res = simulate_fmu(str(fmu), stop_time=STOP, step_size=h, output_interval=h)
    gs = run_cosim(sc, fmu_dir, "gauss-seidel", STOP, h)
    columns = [c for c in res.dtype.names[1:]]
    assert len(columns) >= 20 and {"auv1.x", "auv1.y", "auv1_ctrl.y_e", "auv1_ctrl.F"} <= set(columns)
    assert np.max(np.abs(res["time"] - gs.time)) <= 1e-12
    kinematics = ["auv1.x", "auv1.y", "auv1.psi"]
    assert _worst(res, gs, kinematics + ["auv1.u", "auv1.v", "auv1.r"]) <= 1e-9  # the vehicle's motion: the same master
    names = list(gs.names)
    late = [c for c in columns if float(np.max(np.abs(res[c] - gs.values[:, names.index(c)]))) > 1e-9]
    assert "auv1_ctrl.F" in late and set(late) <= _fed_through(sc, fmu_dir), late
    for c in late:  # an output that depends on an input set later in the step is recorded one step late, exactly
        assert float(np.max(np.abs(res[c][1:] - gs.values[:-1, names.index(c)]))) <= 1e-9, c
    assert _worst(res, run_cosim(sc, fmu_dir, "jacobi", STOP, h), kinematics) > 1e-2  # the bound tells Jacobi apart
    other = toolbox_container(sc, fmu_dir, tmp_path / "vehicle_first", first="auv1")
    res2 = simulate_fmu(str(other), stop_time=STOP, step_size=h, output_interval=h)
    assert 1e-6 < _worst(res2, gs, kinematics) < 1e-2  # another order, another (close) master


def _fed_through(scenario, fmu_dir) -> set:
    """The outputs (``<instance>.<variable>``) whose model description says they depend on a connected input."""
    instances, connections, _, _ = system(scenario, fmu_paths(fmu_dir, None))
    connected = {c.target for c in connections}
    out = set()
    for inst in instances:
        for u in read_model_description(str(inst.fmu)).outputs:
            deps = None if u.dependencies is None else {f"{inst.name}.{d.name}" for d in u.dependencies}
            if deps is None or deps & connected:
                out.add(f"{inst.name}.{u.variable.name}")
    return out


def test_the_doctor_looks_inside_a_toolbox_container(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    fmu = toolbox_container(load_scenario("line"), fmu_dir, tmp_path / "tb", first="auv1_ctrl")
    findings = examine([fmu])
    assert would_load(findings), [f.line() for f in findings if f.ok is False]
    nested = {f.subject for f in findings if f.item == "modules" and f.ok}
    assert nested == {"line.fmu/00", "line.fmu/01"}, nested
    platforms = next(f.message for f in findings if f.subject == "line.fmu" and f.item == "platforms")
    assert "line.so is fmu-manipulation-toolbox's container binary" in platforms and "pythonfmu" not in platforms
    broken = examine([fmu], env={**os.environ, "AUVSYNC_FMU_PYTHON": "/nonexistent"})
    assert not would_load(broken)
    failing = {f.subject for f in broken if f.ok is False and "AUVSYNC_FMU_PYTHON=/nonexistent" in f.message}
    assert failing == {"line.fmu/00", "line.fmu/01"}
