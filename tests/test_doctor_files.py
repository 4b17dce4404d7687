"""auvsync doctor on many files: every file of a --dir reported, each FMU named by path and FMI version, binaries labelled.

(A container of fmu-manipulation-toolbox is checked in tests/test_toolbox.py.)
"""

from __future__ import annotations

import re
import shutil

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.fmus.doctor import examine, would_load


def _doctor(capsys, *argv):
    code = main(["doctor", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_every_file_of_a_dir_is_reported_and_fmi2_and_fmi3_told_apart(fmi3_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    folder = tmp_path / "fmus"
    (folder / "fmi3").mkdir(parents=True)
    shutil.copy(fmi3_dir / "AuvsyncVehicle.fmu", folder / "AuvsyncVehicle.fmu")
    shutil.copy(fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu", folder / "fmi3" / "AuvsyncVehicle.fmu")
    (folder / "Broken.fmu").write_text("not a zip archive")  # sorted before the good ones: it must not stop the others
    code, out, _ = _doctor(capsys, "--dir", folder)
    assert code == 1
    assert re.search(rf"^FAILING Broken.fmu: file: {re.escape(str(folder / 'Broken.fmu'))} is not an FMU", out, re.M), out
    for subject, version, path in (("AuvsyncVehicle.fmu", "2.0", folder / "AuvsyncVehicle.fmu"),
                                   ("fmi3/AuvsyncVehicle.fmu", "3.0", folder / "fmi3" / "AuvsyncVehicle.fmu")):
        assert re.search(rf"^note +{re.escape(subject)}: fmu: {re.escape(str(path))}: FMI {version} Co-Simulation, "
                         "modelIdentifier AuvsyncVehicle", out, re.M), out
        for item in ("platforms", "libpython", "modules", "c host"):
            assert re.search(rf"^ok +{re.escape(subject)}: {item}: ", out, re.M), (subject, item, out)
    assert "3 FMU(s)" in out


def test_two_named_fmus_of_one_name_are_named_by_their_paths(fmi3_dir, monkeypatch):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    findings = examine([fmi3_dir / "AuvsyncController.fmu", fmi3_dir / "fmi3" / "AuvsyncController.fmu"])
    subjects = {f.subject for f in findings if f.subject}
    assert {"AuvsyncController.fmu", "fmi3/AuvsyncController.fmu"} <= subjects, subjects
    versions = {f.subject: f.message for f in findings if f.item == "fmu"}
    assert "FMI 2.0" in versions["AuvsyncController.fmu"] and "FMI 3.0" in versions["fmi3/AuvsyncController.fmu"]


def test_binaries_are_labelled_by_what_they_are(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    out = tmp_path / "Line.fmu"
    assert main(["export-fmu", "line", str(out), "--fmus", str(fmu_dir)]) == 0
    findings = examine([out])
    assert would_load(findings)
    platforms = {f.subject: f.message for f in findings if f.item == "platforms"}
    own = platforms["Line.fmu"]
    assert "fmpy's container binary" in own and "pythonfmu" not in own and "linux64" in own and "win64" in own
    vehicle = platforms["Line.fmu/AuvsyncVehicle"]
    assert re.search(r"linux64: .*AuvsyncVehicle\.so is auvsync's loader shim", vehicle), vehicle
    assert re.search(r"win64: AuvsyncVehicle\.dll is pythonfmu's own binary, without auvsync's loader shim", vehicle), vehicle
    container = [f for f in findings if f.subject == "Line.fmu" and f.item == "container"]
    assert len(container) == 1 and container[0].ok and "AuvsyncController, AuvsyncVehicle" in container[0].message


def test_a_container_naming_a_missing_component_folder_fails(fmu_dir, tmp_path):
    import zipfile

    out = tmp_path / "Line.fmu"
    assert main(["export-fmu", "line", str(out), "--fmus", str(fmu_dir)]) == 0
    gutted = tmp_path / "Gutted.fmu"
    with zipfile.ZipFile(out) as src, zipfile.ZipFile(gutted, "w") as dst:
        for info in src.infolist():
            if not info.filename.startswith("resources/AuvsyncVehicle/"):
                dst.writestr(info, src.read(info.filename))
    findings = examine([gutted])
    assert not would_load(findings)
    failing = [f for f in findings if f.ok is False]
    assert any(f.item == "container" and "'AuvsyncVehicle'" in f.message for f in failing), [f.line() for f in failing]


def _fmpy_made_container(fmu_dir, tmp_path):
    """A container made by fmpy's own create_container_fmu (modelIdentifier container_fmu): the vehicle and controller, unwired."""
    from fmpy import read_model_description
    from fmpy.container_fmu import Configuration
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

    components = [Component(name=name, filename=fmu_dir / f"{name}.fmu",
                            modelDescription=read_model_description(str(fmu_dir / f"{name}.fmu")))
                  for name in ("AuvsyncVehicle", "AuvsyncController")]
    md = ModelDescription(fmiVersion="2.0", modelName="fmpy_made", instantiationToken="{0b1d6c2e-31a5-4b8e-9a57-1f0e6a7c2d40}",
                          coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=0.01),
                          defaultExperiment=DefaultExperiment(startTime="0", stopTime="1", stepSize="0.01"))
    x = ModelVariable(name="vehicle.x", valueReference=0, type="Real", causality="output", variability="continuous",
                      initial="calculated", description="the vehicle's x")
    md.modelVariables.append(x)
    md.outputs = md.initialUnknowns = [Unknown(variable=x)]
    vehicle_x = next(v for v in components[0].modelDescription.modelVariables if v.name == "x")
    config = Configuration(parallelDoStep=False, modelDescription=md, components=components, connections=[],
                           variableMappings={x: [(components[0], vehicle_x)]})
    unzipdir = tmp_path / "unzipped"
    unzipdir.mkdir()
    out = tmp_path / "FmpyMade.fmu"
    create_container_fmu(config, unzipdir, out)
    return out


def test_the_doctor_looks_inside_a_container_made_by_fmpy(fmu_dir, tmp_path, monkeypatch):
    import os

    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    fmu = _fmpy_made_container(fmu_dir, tmp_path)
    findings = examine([fmu])
    nested = {f.subject for f in findings if f.item == "modules" and f.ok}
    assert nested == {"FmpyMade.fmu/AuvsyncVehicle", "FmpyMade.fmu/AuvsyncController"}, [f.line() for f in findings]
    own = next(f.message for f in findings if f.subject == "FmpyMade.fmu" and f.item == "platforms")
    assert "container_fmu.so is fmpy's container binary" in own and "pythonfmu" not in own
    broken = examine([fmu], env={**os.environ, "AUVSYNC_FMU_PYTHON": "/nonexistent"})
    failing = {f.subject for f in broken if f.ok is False and "AUVSYNC_FMU_PYTHON=/nonexistent" in f.message}
    assert failing == nested
