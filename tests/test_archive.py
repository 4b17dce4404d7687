"""Untrusted archives: nothing is written outside the extraction folder, and bad archives are clear errors."""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path

import pytest

from auvsync_orchestrator import cli
from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.fmus.archive import MAX_BYTES, ArchiveError, check_archive, extract_fmu, safe_extract
from auvsync_orchestrator.fmus.system import Instance


def _zip(path: Path, members) -> Path:
    """members: (name, data) or (ZipInfo, data)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members:
            z.writestr(name, data)
    return path


def _listing(root: Path) -> set:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("name, why", [
    ("../evil", "climbs out"),
    ("resources/../../evil", "climbs out"),
    ("/tmp/auvsync_evil_absolute", "absolute path"),
    ("C:/evil", "absolute path"),
    ("..\\evil", "backslash"),
])
def test_member_paths_out_of_the_folder_are_refused_and_nothing_is_written(tmp_path, name, why):
    archive = _zip(tmp_path / "bad.fmu", [("modelDescription.xml", b"<x/>"), (name, b"owned")])
    dest = tmp_path / "box" / "dest"
    before = _listing(tmp_path)
    with pytest.raises(ArchiveError, match=why) as err:
        safe_extract(archive, dest)
    assert repr(name) in str(err.value) and "bad.fmu" in str(err.value)
    assert _listing(tmp_path) - before <= {"box", "box/dest"}  # at most the (empty) folder
    assert not dest.exists() or not any(dest.iterdir())
    assert not Path("/tmp/auvsync_evil_absolute").exists()
    assert not (tmp_path / "evil").exists() and not (tmp_path / "box" / "evil").exists()


def test_symlink_member_is_refused(tmp_path):
    link = zipfile.ZipInfo("resources/link")
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    archive = _zip(tmp_path / "link.fmu", [("modelDescription.xml", b"<x/>"), (link, "/etc/passwd")])
    with pytest.raises(ArchiveError, match="symbolic link"):
        safe_extract(archive, tmp_path / "dest")
    assert not (tmp_path / "dest" / "resources").exists()


def test_size_limit_counts_what_is_decompressed(tmp_path):
    archive = _zip(tmp_path / "bomb.fmu", [("modelDescription.xml", b"<x/>"), ("resources/zeros", b"\0" * 5_000_000)])
    assert archive.stat().st_size < 50_000  # compresses > 100:1
    with pytest.raises(ArchiveError, match="more than the limit of 1000000"):
        check_archive(archive, max_bytes=1_000_000)
    # headers that lie (10 bytes) are caught while decompressing: the limit counts real bytes, and the CRC fails
    with zipfile.ZipFile(archive) as z:
        info = z.getinfo("resources/zeros")
        central = z.start_dir
    data = bytearray(archive.read_bytes())
    local = info.header_offset
    assert data[local:local + 4] == b"PK\x03\x04"
    data[local + 22:local + 26] = (10).to_bytes(4, "little")
    entry = data.find(b"PK\x01\x02", central)
    while data[entry + 46:entry + 46 + len("resources/zeros")] != b"resources/zeros":
        entry = data.find(b"PK\x01\x02", entry + 4)
    data[entry + 24:entry + 28] = (10).to_bytes(4, "little")
    archive.write_bytes(bytes(data))
    assert check_archive(archive, max_bytes=1_000_000)  # the headers alone look harmless
    with pytest.raises(ArchiveError, match="corrupt"):
        safe_extract(archive, tmp_path / "dest", max_bytes=1_000_000)
    assert sum(p.stat().st_size for p in (tmp_path / "dest").rglob("*") if p.is_file()) <= 1_000_000


@pytest.mark.parametrize("content, why", [
    (b"", "not a zip archive"),
    (b"PK\x03\x04 this is not really a zip file", "not a zip archive"),
    (bytes(range(256)) * 40, "not a zip archive"),
])
def test_corrupt_or_foreign_files_are_clear_errors(tmp_path, content, why):
    path = tmp_path / "broken.fmu"
    path.write_bytes(content)
    with pytest.raises(ArchiveError, match=why):
        safe_extract(path, tmp_path / "dest")


def test_corrupt_member_data_is_a_clear_error(tmp_path):
    archive = _zip(tmp_path / "crc.fmu", [("modelDescription.xml", b"<x/>" * 1000), ("resources/data", b"abc" * 10000)])
    data = bytearray(archive.read_bytes())
    at = data.find(b"resources/data") + len("resources/data") + 20  # inside the compressed data of that member
    data[at:at + 8] = b"\xff" * 8
    archive.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match="corrupt"):
        safe_extract(archive, tmp_path / "dest")


def test_duplicate_and_case_colliding_members_are_refused(tmp_path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns about the duplicate name
        archive = _zip(tmp_path / "dup.fmu", [("a/B.txt", b"1"), ("a/b.txt", b"2")])
    with pytest.raises(ArchiveError, match="land on the same path"):
        safe_extract(archive, tmp_path / "dest")


@pytest.mark.parametrize("members, why", [
    (["a/b", "a//b"], "'a/b' and 'a//b' land on the same path"),
    (["a/b", "a/./b"], "'a/b' and 'a/./b' land on the same path"),
    (["./c", "c"], "'./c' and 'c' land on the same path"),
    (["resources/A.txt", "RESOURCES/a.TXT"], "land on the same path"),
    (["d", "d/e"], "member 'd' is a file, but member 'd/e' needs a folder there"),
    (["d/e", "d"], "member 'd' is a file, but member 'd/e' needs a folder there"),
    (["x/D", "x/d/e/f"], "member 'x/D' is a file, but member 'x/d/e/f' needs a folder there"),
    (["./", "m"], "names the extraction folder itself"),
])
def test_members_that_collide_are_refused_before_anything_is_written(tmp_path, members, why):
    """Before, `a//b` and a file `d` beside `d/e` passed the check and failed half-way through the extraction ("written twice")."""
    archive = _zip(tmp_path / "clash.fmu", [("modelDescription.xml", b"<x/>")] + [(name, b"data") for name in members])
    with pytest.raises(ArchiveError, match=why):
        check_archive(archive)
    dest = tmp_path / "dest"
    with pytest.raises(ArchiveError, match=why):
        safe_extract(archive, dest)
    assert not dest.exists()  # refused before the folder was even made


def test_a_folder_member_and_files_in_it_are_fine(tmp_path):
    archive = _zip(tmp_path / "ok.fmu", [("resources/", b""), ("resources/a.txt", b"1"), ("resources/sub/b.txt", b"2")])
    dest = safe_extract(archive, tmp_path / "dest")
    assert (dest / "resources" / "sub" / "b.txt").read_bytes() == b"2"


def _bomb(path: Path, size: int) -> Path:
    """An FMU-looking archive with one member of ``size`` zero bytes (deflate: about 1030:1)."""
    return _zip(path, [("modelDescription.xml", b"<x/>"), ("resources/zeros", b"\0" * size)])


def test_a_member_that_expands_more_than_the_ratio_limit_is_refused(tmp_path, monkeypatch):
    """The issue's 306 KB member expanding to 300 MB (1028:1) passed the 2 GiB limit; here at 1/15 of the scale."""
    monkeypatch.delenv("AUVSYNC_ARCHIVE_MAX_RATIO", raising=False)
    monkeypatch.delenv("AUVSYNC_ARCHIVE_MAX_MB", raising=False)
    archive = _bomb(tmp_path / "bomb.fmu", 20_000_000)
    with zipfile.ZipFile(archive) as z:
        info = z.getinfo("resources/zeros")
    assert 900 < info.file_size / info.compress_size < 1100 and info.file_size < MAX_BYTES  # within the size limit
    with pytest.raises(ArchiveError, match=r"member 'resources/zeros' expands \d+ bytes to 20000000 \(\d+:1\), more than the limit of 100:1"):
        safe_extract(archive, tmp_path / "dest")
    assert not (tmp_path / "dest").exists()
    # a small member may compress as well as it likes (it cannot fill a disk): 1 MiB is the grace
    small = _bomb(tmp_path / "small.fmu", 1_000_000)
    assert (safe_extract(small, tmp_path / "small") / "resources" / "zeros").stat().st_size == 1_000_000
    # the limit is configurable, per call or for every extraction
    assert safe_extract(archive, tmp_path / "allowed", max_ratio=2000).is_dir()
    monkeypatch.setenv("AUVSYNC_ARCHIVE_MAX_RATIO", "2000")
    assert check_archive(archive)
    monkeypatch.setenv("AUVSYNC_ARCHIVE_MAX_RATIO", "lots")
    with pytest.raises(ArchiveError, match="AUVSYNC_ARCHIVE_MAX_RATIO='lots': must be a number > 0"):
        check_archive(archive)


def test_the_whole_archive_may_not_expand_more_than_the_ratio_limit(tmp_path):
    """Many members, each below the grace, together 80 MB from ~80 KB (as an archive of overlapping members would)."""
    archive = _zip(tmp_path / "many.fmu", [(f"resources/z{i}", b"\0" * 1_000_000) for i in range(80)])
    with pytest.raises(ArchiveError, match=r"bytes expand to 80000000 \(\d+:1\), more than the limit of 100:1"):
        check_archive(archive)


def test_the_ratio_is_counted_while_decompressing_too(tmp_path, monkeypatch):
    """Should the header check be passed (here: skipped), the extraction stops at the limit by what it decompressed."""
    import auvsync_orchestrator.fmus.archive as arc

    archive = _bomb(tmp_path / "bomb.fmu", 20_000_000)
    infos = zipfile.ZipFile(archive).infolist()
    monkeypatch.setattr(arc, "check_archive", lambda *args, **kwargs: infos)
    with pytest.raises(ArchiveError, match="expands more than the limit of 100:1"):
        safe_extract(archive, tmp_path / "dest")
    written = sum(p.stat().st_size for p in (tmp_path / "dest").rglob("*") if p.is_file())
    assert written <= 100 * archive.stat().st_size + (1 << 20)  # at most one chunk past the limit


def test_the_default_size_limit_is_512_mib_and_configurable(tmp_path, monkeypatch):
    import os

    assert MAX_BYTES == 512 * 1024**2
    archive = _zip(tmp_path / "big.fmu", [("resources/noise", os.urandom(2_000_000))])  # incompressible: ratio 1
    assert check_archive(archive)
    monkeypatch.setenv("AUVSYNC_ARCHIVE_MAX_MB", "1")
    with pytest.raises(ArchiveError, match="2000000 bytes once uncompressed, more than the limit of 1048576"):
        safe_extract(archive, tmp_path / "dest")
    monkeypatch.setenv("AUVSYNC_ARCHIVE_MAX_MB", "-3")
    with pytest.raises(ArchiveError, match="AUVSYNC_ARCHIVE_MAX_MB='-3': must be a number > 0"):
        check_archive(archive)


def test_extraction_needs_an_empty_folder(tmp_path):
    archive = _zip(tmp_path / "ok.fmu", [("modelDescription.xml", b"<x/>")])
    dest = tmp_path / "dest"
    dest.mkdir()
    (dest / "already").write_text("here")
    with pytest.raises(ArchiveError, match="not empty"):
        safe_extract(archive, dest)


def test_a_real_fmu_extracts_and_runs(fmu_dir, tmp_path):
    folder = Path(extract_fmu(fmu_dir / "AuvsyncVehicle.fmu"))
    with zipfile.ZipFile(fmu_dir / "AuvsyncVehicle.fmu") as z:
        names = {i.filename for i in z.infolist() if not i.is_dir()}
    assert {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()} == names
    binary = folder / "binaries" / "linux64" / "AuvsyncVehicle.so"
    assert binary.stat().st_mode & 0o111  # still executable
    fixed = {f"v.{n}": 0.0 for n in ("F", "Gamma", "F_dot", "Gamma_dot", "current_x", "current_y")}
    res = CoSimulation([Instance("v", fmu_dir / "AuvsyncVehicle.fmu", {"u0": 1.0})], [], fixed).run(1.0, 0.1)
    assert 0.5 < res.column("v.x")[-1] < 1.0  # coasting from 1 m/s against drag


def test_master_and_cli_refuse_an_unsafe_fmu(fmu_dir, tmp_path, capsys):
    """An FMU with a '../' member is refused before anything is extracted: exit 2 from ``auvsync run``."""
    evil = tmp_path / "fmus"
    evil.mkdir()
    for f in fmu_dir.glob("*.fmu"):  # (the FMI 3 builds of other tests sit in its fmi3/ subfolder)
        (evil / f.name).write_bytes(f.read_bytes())
    with zipfile.ZipFile(evil / "AuvsyncVehicle.fmu", "a") as z:
        z.writestr("../../auvsync_evil_from_fmu", b"owned")
    # keep it "current" so that the run does not rebuild it
    code = cli.main(["run", "line", "--stop-time", "0.1", "--quiet", "--out", str(tmp_path / "out"), "--fmus", str(evil)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "AuvsyncVehicle.fmu" in err and "climbs out" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "auvsync_evil_from_fmu").exists() and not Path("/tmp/auvsync_evil_from_fmu").exists()


def test_corrupt_fmu_given_to_the_master_is_a_clear_error(tmp_path):
    from auvsync_orchestrator.cosim.master import SystemError_

    bad = tmp_path / "Bad.fmu"
    bad.write_bytes(b"PK\x03\x04" + bytes(200))
    with pytest.raises(ArchiveError, match="Bad.fmu: not a zip archive"):
        CoSimulation([Instance("b", bad)], [])
    no_xml = _zip(tmp_path / "NoXml.fmu", [("resources/x", b"1")])
    with pytest.raises(SystemError_, match="instance 'b': .*NoXml.fmu: its modelDescription.xml cannot be read"):
        CoSimulation([Instance("b", no_xml)], [])
    broken_xml = _zip(tmp_path / "BrokenXml.fmu", [("modelDescription.xml", b"<fmiModelDescription fmiVersion='2.0'")])
    with pytest.raises(SystemError_, match="BrokenXml.fmu: its modelDescription.xml cannot be read"):
        CoSimulation([Instance("b", broken_xml)], [])
