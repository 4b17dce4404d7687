"""Compiled files kept between builds (auvsync_orchestrator.common.filecache): the same binaries, fewer compiles, nothing planted.

The C FMUs' binaries are linked from object files kept per source and flags;
the Python FMUs' loader shim is kept whole.  Each test points AUVSYNC_CACHE
at a folder of its own and counts the compiler's runs (``filecache._run``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from auvsync_orchestrator.common import filecache
from auvsync_orchestrator.fmus import build
from auvsync_orchestrator.fmus.cfmu import compile as cc
from auvsync_orchestrator.fmus.cfmu import package

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
LINUX = cc.BY_NAME["x86_64-linux"]
NOBODY = 65534


@pytest.fixture
def compiles(tmp_path, monkeypatch):
    """The compiler's runs of filecache (a list of commands), with the cache in ``tmp_path/cache``."""
    monkeypatch.setenv("AUVSYNC_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("AUVSYNC_BUILD_CACHE", raising=False)
    runs, real = [], filecache._run
    monkeypatch.setattr(filecache, "_run", lambda cmd: (runs.append(cmd), real(cmd))[1])
    return runs


@pytest.fixture
def preprocessed(monkeypatch):
    """The preprocessor's runs of filecache (``-E``: a source's key), a list of commands."""
    runs, real = [], filecache._preprocess
    monkeypatch.setattr(filecache, "_preprocess", lambda cmd: (runs.append(cmd), real(cmd))[1])
    return runs


def _objects(tmp_path) -> list:
    folder = tmp_path / "cache" / "objects"
    return sorted(p.name for p in folder.iterdir() if not p.name.endswith(".sha256")) if folder.is_dir() else []


def _library(fmu: Path, entry: str) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        return z.read(entry)


def test_a_second_build_compiles_nothing_and_links_the_same_library(tmp_path, compiles, preprocessed):
    spec = build.specs(2)["vehicle"]
    first, _ = package.build_c_fmu(spec, tmp_path / "a", platforms=["x86_64-linux"])
    with zipfile.ZipFile(first) as z:
        sources = sorted(n for n in z.namelist() if n.startswith("sources/") and n.endswith(".c"))
        z.extractall(tmp_path / "unpacked")
    assert len(compiles) == len(preprocessed) == len(sources) >= 10 and len(_objects(tmp_path)) == len(sources)
    second, _ = package.build_c_fmu(spec, tmp_path / "b", platforms=["x86_64-linux"])
    assert len(compiles) == len(sources)  # every object came from the cache
    assert len(preprocessed) == len(sources)  # and every key from its manifest: nothing preprocessed again
    entry = f"binaries/linux64/{spec.model_identifier}.so"
    assert _library(first, entry) == _library(second, entry)
    # ... and it is the library one cc command of all the sources makes
    folder = tmp_path / "unpacked" / "sources"
    one = tmp_path / "one" / f"{LINUX.name}.so"
    one.parent.mkdir()
    subprocess.run(["cc", *cc.FLAGS, *LINUX.link, f"-I{folder}", "-o", str(one), *sorted(map(str, folder.glob("*.c"))), "-lm"],
                   check=True, capture_output=True)
    assert one.read_bytes() == _library(first, entry)
    # the controller shares the C core's sources: only its own few are compiled
    before = len(compiles)
    package.build_c_fmu(build.specs(2)["controller"], tmp_path / "a", platforms=["x86_64-linux"])
    assert 0 < len(compiles) - before <= 4, compiles[before:]


def test_the_loader_shim_is_compiled_once_for_every_python_fmu(tmp_path, compiles):
    build.build_all(tmp_path / "fmus", fleet_sizes=(3,))
    shims = [cmd for cmd in compiles if str(build.shim_source()) in cmd]
    assert len(shims) == 1, compiles  # three FMUs, one compile
    build.build_all(tmp_path / "fmus", fleet_sizes=(3,), fmi=3)
    assert len([cmd for cmd in compiles if str(build.shim_source()) in cmd]) == 2  # the FMI 3 shim is another


def _pair(folder: Path, value: str) -> list:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "h.h").write_text(f"#define VALUE {value}\n")
    (folder / "a.c").write_text('#include "h.h"\n__attribute__((visibility("default"))) double a(void) { return VALUE; }\n')
    (folder / "b.c").write_text('__attribute__((visibility("default"))) double b(double x) { return 2.0 * x; }\n')
    return [folder / "a.c", folder / "b.c"]


def test_a_changed_header_compiles_again_only_the_source_that_includes_it(tmp_path, compiles, preprocessed):
    first = cc.compile_library(LINUX, _pair(tmp_path / "src1", "1.5"), tmp_path / "src1", tmp_path / "one.so")
    assert len(compiles) == len(preprocessed) == 2
    cc.compile_library(LINUX, _pair(tmp_path / "src2", "1.5"), tmp_path / "src2", tmp_path / "same.so")
    assert len(compiles) == len(preprocessed) == 2  # another folder, the same files: no compile, the keys from the manifests
    changed = cc.compile_library(LINUX, _pair(tmp_path / "src3", "2.5"), tmp_path / "src3", tmp_path / "other.so")
    assert len(compiles) == len(preprocessed) == 3 and all(str(tmp_path / "src3" / "a.c") in run[-1] for run in (compiles, preprocessed))
    cc.compile_library(LINUX, _pair(tmp_path / "src6", "1.5"), tmp_path / "src6", tmp_path / "back.so")
    assert len(compiles) == len(preprocessed) == 3  # the first header again: a variant the manifest keeps
    _pair(tmp_path / "src5", "2.5")
    (tmp_path / "src5" / "math.h").write_text("#error a header beside the sources could hide the system's\n")
    cc.compile_library(LINUX, _pair(tmp_path / "src5", "2.5"), tmp_path / "src5", tmp_path / "more.so")
    assert len(preprocessed) == 5 and len(compiles) == 3  # another folder's files: preprocessed again, the same objects
    assert (tmp_path / "same.so").read_bytes() == first.read_bytes() != changed.read_bytes()
    sanitized = cc.compile_library(LINUX, _pair(tmp_path / "src4", "1.5"), tmp_path / "src4", tmp_path / "asan.so", sanitize=True)
    assert len(compiles) == 5 and sanitized.read_bytes() != first.read_bytes()  # other flags, other objects


def test_a_changed_or_planted_manifest_is_not_believed(tmp_path, compiles, preprocessed):
    clean = cc.compile_library(LINUX, _pair(tmp_path / "src", "1.5"), tmp_path / "src", tmp_path / "clean.so").read_bytes()
    manifests = sorted((tmp_path / "cache" / "manifests").glob("*.deps"))
    assert len(manifests) == 2 and len(preprocessed) == 2
    for manifest in manifests:  # each made to name the other's object, without its sha256 to match
        key, *files = manifest.read_text().splitlines()
        manifest.write_text("\n".join([f"{key[::-1]}", *files]) + "\n")
    again = cc.compile_library(LINUX, _pair(tmp_path / "src", "1.5"), tmp_path / "src", tmp_path / "again.so").read_bytes()
    assert again == clean and len(preprocessed) == 4 and len(compiles) == 2  # the keys from the text, the objects kept
    assert all(filecache.verified(m) for m in manifests)  # and the manifests written again


PLANTED = r"""
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
    const char *marker = getenv("AUVSYNC_TEST_PLANTED");
    if (marker) { FILE *f = fopen(marker, "w"); if (f) { fputs("planted\n", f); fclose(f); } }
}
__attribute__((visibility("default"))) double a(void) { return -1.0; }
"""


@pytest.mark.parametrize("how", ["sidecar", "mode", "symlink", "owner"])
def test_a_planted_object_is_never_linked(tmp_path, compiles, how):
    if how == "owner" and os.geteuid() != 0:
        pytest.skip("chown to another user needs root")
    clean = cc.compile_library(LINUX, _pair(tmp_path / "src", "1.5"), tmp_path / "src", tmp_path / "clean.so").read_bytes()
    (tmp_path / "planted.c").write_text(PLANTED)
    planted = tmp_path / "planted.o"
    subprocess.run(["cc", "-fPIC", "-c", "-o", str(planted), str(tmp_path / "planted.c")], check=True, capture_output=True)
    folder = tmp_path / "cache" / "objects"
    for name in _objects(tmp_path):  # each kept object replaced by the planted one, with a sidecar to match
        kept = folder / name
        kept.unlink()
        if how == "symlink":
            kept.symlink_to(planted)
        else:
            shutil.copyfile(planted, kept)
        digest = hashlib.sha256(planted.read_bytes()).hexdigest()
        filecache.sidecar(kept).write_text(("0" * 64 if how == "sidecar" else digest) + "\n")
        if how == "mode":
            kept.chmod(0o666)
        if how == "owner":
            os.chown(kept, NOBODY, NOBODY)
            os.chown(filecache.sidecar(kept), NOBODY, NOBODY)
    again = cc.compile_library(LINUX, _pair(tmp_path / "src", "1.5"), tmp_path / "src", tmp_path / "again.so")
    assert again.read_bytes() == clean and len(compiles) == 4  # compiled again, both
    assert all(filecache.verified(folder / name) for name in _objects(tmp_path))  # and replaced by ours


def test_no_cache_when_it_is_off_or_cannot_be_trusted(tmp_path, compiles, monkeypatch):
    monkeypatch.setenv("AUVSYNC_BUILD_CACHE", "0")
    clean = cc.compile_library(LINUX, _pair(tmp_path / "src", "1.5"), tmp_path / "src", tmp_path / "off.so").read_bytes()
    assert not (tmp_path / "cache").exists() and len(compiles) == 2
    monkeypatch.delenv("AUVSYNC_BUILD_CACHE")
    (tmp_path / "cache").mkdir(mode=0o777)
    (tmp_path / "cache").chmod(0o777)  # writable by others: not used
    again = cc.compile_library(LINUX, _pair(tmp_path / "src", "1.5"), tmp_path / "src", tmp_path / "open.so").read_bytes()
    assert again == clean and len(compiles) == 4 and not (tmp_path / "cache" / "objects").exists()


def test_a_refused_source_is_named_with_the_compilers_words(tmp_path, compiles):
    sources = _pair(tmp_path / "src", "1.5")
    sources[1].write_text("double b(double x) { return x }\n")
    with pytest.raises(cc.CompileError, match=r"x86_64-linux: compiling broken\.so failed:\n(.|\n)*b\.c.*expected"):
        cc.compile_library(LINUX, sources, tmp_path / "src", tmp_path / "broken.so")
    assert not (tmp_path / "broken.so").exists()


def test_the_objects_kept_are_the_newest(tmp_path, compiles, monkeypatch):
    monkeypatch.setattr(filecache, "MAX_OBJECTS", 4)
    for i in range(6):
        cc.compile_library(LINUX, _pair(tmp_path / f"src{i}", f"{i}.5"), tmp_path / f"src{i}", tmp_path / f"{i}.so")
        assert len(_objects(tmp_path)) <= 4
    newest = cc.compile_library(LINUX, _pair(tmp_path / "src5", "5.5"), tmp_path / "src5", tmp_path / "last.so")
    assert newest.read_bytes() == (tmp_path / "5.so").read_bytes() and len(compiles) == 7  # b.c once, a.c for each value; the last two kept
