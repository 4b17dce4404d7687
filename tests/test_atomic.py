"""Files a crash or a neighbour cannot damage (issue 19): whole or not at all, unique temporary names, the umask's mode.

Every file a reader may open while we write it (summary.json, network_events.csv,
the campaign's records, manifest and report, the FMUs and SSP archives) goes
through auvsync_orchestrator.common.atomic: a temporary file of its own beside the target,
renamed over it when whole.
"""

from __future__ import annotations

import json
import os
import stat
import zipfile
from contextlib import contextmanager
from pathlib import Path

import pytest

from auvsync_orchestrator.common import atomic


@contextmanager
def _umask(mask):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _renames(monkeypatch) -> list:
    """Record every os.replace (source, target) from here on (and still do it)."""
    seen = []
    real = os.replace

    def replace(src, dst, *args, **kwargs):
        seen.append((Path(src), Path(dst)))
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", replace)
    return seen


def _renamed_into(seen, path: Path) -> bool:
    """``path`` was written by a rename from a hidden temporary file of its own folder."""
    return any(dst == path and src.parent == path.parent and src.name.startswith(f".{path.name}.") and src.name.endswith(".tmp")
               for src, dst in seen)


def test_a_write_cut_short_leaves_the_old_file_and_no_temporary_file(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    atomic.write_json_atomic(target, {"status": "old"})

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)  # the new content is written to the temporary file, then this fails
    with pytest.raises(OSError, match="No space left"):
        atomic.write_json_atomic(target, {"status": "new", "data": list(range(10_000))})
    with pytest.raises(OSError, match="No space left"):
        atomic.write_text_atomic(tmp_path / "summary.md", "never written")
    assert json.loads(target.read_text()) == {"status": "old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]  # no half-written or temporary file


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664), (0o077, 0o600)])
def test_files_get_the_mode_of_the_umask_not_mkstemps_0600(mask, mode, tmp_path):
    with _umask(mask):
        assert atomic.umask() == mask and os.umask(mask) == mask  # read without changing it
        path = atomic.write_text_atomic(tmp_path / "f.csv", "a,b\n")
        with atomic.atomic_path(tmp_path / "g.zip") as tmp:
            assert _mode(tmp) == 0o600  # (mkstemp's)
            tmp.write_bytes(b"zip")
    assert _mode(path) == _mode(tmp_path / "g.zip") == mode


def test_two_writers_of_one_file_get_temporary_files_of_their_own(tmp_path):
    target = tmp_path / "AuvsyncVehicle.fmu"
    with atomic.atomic_path(target) as first, atomic.atomic_path(target) as second:
        assert first != second and first.parent == second.parent == tmp_path
        first.write_bytes(b"first")
        second.write_bytes(b"second")
    assert target.read_bytes() == b"first"  # the last rename wins, with a whole file
    assert [p.name for p in tmp_path.iterdir()] == [target.name]


def test_campaign_records_manifest_and_report_are_renamed_into_place_group_readable(tmp_path, monkeypatch):
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.records import CampaignDir
    from auvsync_orchestrator.campaign.report import write_report
    from auvsync_orchestrator.campaign.spec import parse_spec

    plan = make_plan(parse_spec({"campaign": {"scenario": "line", "engine": "reference"}, "parameters": {"gains.k1": [1.0, 2.0]}}))
    seen = _renames(monkeypatch)
    with _umask(0o022):
        store = CampaignDir(tmp_path / "c")
        store.prepare(plan, {})
        record = store.write_record({"run_id": "r000000", "status": "failed", "error": "x", "metrics": {}})
        written = [store.manifest_path, store.design_path, record] + [p for p in write_report(store.path) if p.suffix != ".png"]
    assert [p.name for p in written] == ["manifest.json", "design.json", "r000000.json", "results.parquet", "failures.csv", "summary.md",
                                         "summary.json"]
    for path in written:
        assert _renamed_into(seen, path), path
        assert _mode(path) == 0o644, (path, oct(_mode(path)))  # a group (and others) can read them, as the umask says
    assert not [p for p in store.path.rglob(".*.tmp")]


def test_a_run_renames_its_summary_and_its_event_log_into_place(tmp_path, fmu_dir, monkeypatch, capsys):
    from auvsync_orchestrator.cli import main

    seen = _renames(monkeypatch)
    for engine in ("cosim", "reference"):
        out = tmp_path / engine
        with _umask(0o022):
            fmus = ["--fmus", str(fmu_dir)] if engine == "cosim" else []  # (run refuses --fmus with the reference engine)
            assert main(["run", "case1_acoustic", "--engine", engine, "--stop-time", "12", "--out", str(out), *fmus,
                         "--quiet", "--no-results-csv"]) == 0
        for name in ("summary.json", "network_events.csv"):
            assert _renamed_into(seen, out / name), (engine, name, seen)
            assert _mode(out / name) == 0o644
        log = (out / "network_events.csv").read_text().splitlines()
        sent = sum(line.split(",")[1] == "sent" for line in log[1:])
        assert log[0] == "time,event,sender,receiver,stamp" and sent == 3  # (the TDMA slots in [0, 12))
        assert json.loads((out / "summary.json").read_text())["network"]["transmissions_total"] == sent
        assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "network_events.csv", "scenario.json", "summary.json"]  # no temporary file
    capsys.readouterr()


def test_two_exports_into_one_archive_do_not_write_into_each_others_file(tmp_path, fmu_dir, monkeypatch):
    """Two runs of a job array exporting (or building) into one folder at once: before, both wrote `<name>.ssp.part`."""
    from auvsync_orchestrator.fmus import export
    from auvsync_orchestrator.scenario import load_scenario

    scenario = load_scenario("case1")
    target = tmp_path / "case1.ssp"
    real = zipfile.ZipFile.write
    calls = []

    def write(self, *args, **kwargs):  # the first export, half-way, lets a second one run to the end
        calls.append(args[0])
        if len(calls) == 1:
            export.export_ssp(scenario, target, fmu_dir)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "write", write)
    assert export.export_ssp(scenario, target, fmu_dir) == target
    with zipfile.ZipFile(target) as z:
        assert z.testzip() is None
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/AuvsyncController.fmu", "resources/AuvsyncSync4.fmu",
                                        "resources/AuvsyncVehicle.fmu"]
    assert [p.name for p in tmp_path.iterdir()] == ["case1.ssp"]


def test_two_builds_into_one_fmus_folder_do_not_write_into_each_others_file(tmp_path, monkeypatch):
    from auvsync_orchestrator.fmus import build

    spec = build.SPECS["controller"]
    real = build._entry
    calls = []

    def entry(name, mode):  # the first build, half-way through writing its archive, lets a second one build to the end
        calls.append(name)
        if len(calls) == 1:
            build.build_fmu(spec, tmp_path)
        return real(name, mode)

    monkeypatch.setattr(build, "_entry", entry)
    fmu = build.build_fmu(spec, tmp_path)
    assert len(calls) >= 2 and [p.name for p in tmp_path.iterdir()] == [fmu.name]  # one whole FMU, no temporary file
    with zipfile.ZipFile(fmu) as z:
        assert z.testzip() is None and f"binaries/linux64/{spec.model_identifier}.shim.cfg" in z.namelist()
    assert build.is_current(spec, fmu)


def test_a_second_process_waits_for_the_first_ones_build_and_builds_nothing(tmp_path):
    """Two runs (or a campaign's workers) that share an FMU folder build a missing FMU once, under the folder's lock."""
    import subprocess
    import sys

    from auvsync_orchestrator.fmus import build
    from auvsync_orchestrator.fmus.system import _build_lock

    spec = build.SPECS["controller"]
    child = ("import sys; from auvsync_orchestrator.fmus import build; from auvsync_orchestrator.fmus.system import build_stale; "
             "print(len(build_stale(sys.argv[1], [build.SPECS['controller']])))")
    with _build_lock(tmp_path):
        second = subprocess.Popen([sys.executable, "-c", child, str(tmp_path)], stdout=subprocess.PIPE, text=True)
        fmu = build.build_fmu(spec, tmp_path)  # the first process builds while the second waits for the lock
        stamp = fmu.stat().st_mtime_ns
        assert second.poll() is None  # still waiting
    out, _ = second.communicate(timeout=120)
    assert second.returncode == 0 and out.strip() == "0"  # it found the FMU current: nothing built
    assert fmu.stat().st_mtime_ns == stamp and build.is_current(spec, fmu)


def test_scratch_files_are_renamed_whole_without_a_flush_and_a_batch_flushes_its_folder(tmp_path, monkeypatch):
    from auvsync_orchestrator.campaign.batches import write_batch

    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(os.path.realpath(f"/proc/self/fd/{fd}")) or real_fsync(fd))
    atomic.write_text_atomic(tmp_path / "kept.txt", "kept")
    assert len(synced) == 1 and synced[0].startswith(str(tmp_path / ".kept.txt."))
    synced.clear()
    with atomic.scratch_files():
        atomic.write_json_atomic(tmp_path / "summary.json", {"a": 1})
        assert synced == []  # written whole and renamed, not flushed
    assert json.loads((tmp_path / "summary.json").read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary file left
    atomic.write_text_atomic(tmp_path / "after.txt", "after")  # the flush is back once the block ends
    assert len(synced) == 1
    synced.clear()
    (tmp_path / "records").mkdir()
    write_batch(tmp_path / "records" / "batch-000001.parquet", [{"run_id": "r000000", "status": "ok", "metrics": {"m": 1.0}}], ["m"])
    assert len(synced) == 2 and synced[0].startswith(str(tmp_path / "records" / ".batch-000001.parquet."))
    assert synced[1] == str(tmp_path / "records")  # the batch file, then its folder (the rename)
