"""auvsync doctor on many files: every file of a --dir reported, each FMU named by path and FMI version, binaries labelled.

(A container of fmu-manipulation-toolbox is checked in tests/test_toolbox.py.)
"""

from __future__ import annotations

import re
import shutil

from orchestrator.cli import main
from orchestrator.fmus.doctor import examine, would_load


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
