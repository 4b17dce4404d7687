"""The C stepping loop's library is one this user built: never a file someone else planted (auvsync_orchestrator.cosim.native).

A planted library here has a constructor that writes a marker file when it
is loaded (and the entry point's name), and a correct sha256 sidecar: an
attacker can compute both.  Each load happens in a fresh process (a loaded
library stays loaded), with ``TMPDIR`` and ``AUVSYNC_CACHE`` pointed into
the test's folder; the old fallback ``$TMPDIR/auvsync-<uid>`` holds a
planted copy too.  Foreign owners are made with ``chown`` (the tests run as
root; otherwise they are skipped).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from auvsync_orchestrator.cosim import native

NOBODY = 65534
PLANTED_C = r"""
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
    const char *marker = getenv("AUVSYNC_TEST_PLANTED");
    if (marker) { FILE *f = fopen(marker, "w"); if (f) { fputs("the planted library ran\n", f); fclose(f); } }
}
long auvsync_run_steps(void) { return -1; }
"""
LOAD = ("import json; from auvsync_orchestrator.cosim import native; fn = native.load(); "
        "print(json.dumps({'loaded': fn is not None, 'path': native.library_path(), 'cache': native.cache_problem(), "
        "'why': native.why_not()}))")

needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")


@pytest.fixture(scope="module")
def planted_so(tmp_path_factory):
    if shutil.which(os.environ.get("CC", "cc")) is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("planted")
    (folder / "planted.c").write_text(PLANTED_C)
    subprocess.run([os.environ.get("CC", "cc"), "-shared", "-fPIC", "-o", str(folder / "planted.so"), str(folder / "planted.c")],
                   check=True, capture_output=True)
    return folder / "planted.so"


def _plant(folder: Path, planted: Path, owner: int | None = None) -> Path:
    """A copy of the planted library under the name the loader looks for, with a matching sidecar."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / native.library_name()
    shutil.copyfile(planted, target)
    target.with_name(target.name + ".sha256").write_text(hashlib.sha256(target.read_bytes()).hexdigest() + "\n")
    if owner is not None:
        for path in (target, target.with_name(target.name + ".sha256"), folder):
            os.chown(path, owner, owner)
    return target


def _load(tmp_path: Path, cache: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", LOAD], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, AUVSYNC_CACHE=str(cache), TMPDIR=str(tmp_path / "tmp"),
                                   AUVSYNC_TEST_PLANTED=str(tmp_path / "marker"), AUVSYNC_C_LOOP="1"))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _private_fallback(tmp_path: Path, got: dict) -> None:
    """Loaded from a private folder of the process (in TMPDIR), which the process removed when it ended."""
    path = Path(got["path"])
    assert got["loaded"] and path.parent.parent == tmp_path / "tmp" and path.parent.name.startswith("auvsync-native-"), got
    assert not path.parent.exists()  # removed at the exit of the process that made it
    assert not (tmp_path / "marker").exists()  # no planted code ran


@pytest.fixture
def tmp_with_old_fallback(tmp_path, planted_so):
    """TMPDIR holding the old predictable fallback folder auvsync-<uid>, made by someone else, with a library in it."""
    (tmp_path / "tmp").mkdir()
    old = tmp_path / "tmp" / f"auvsync-{os.getuid()}"
    _plant(old, planted_so, NOBODY if os.geteuid() == 0 else None)
    os.chmod(old, 0o777)
    return tmp_path


@needs_root
@pytest.mark.parametrize("owner, mode", [(NOBODY, 0o755), (NOBODY, 0o777), (0, 0o777), (0, 0o775)],
                         ids=["foreign", "foreign-world-writable", "world-writable", "group-writable"])
def test_a_library_planted_in_a_cache_folder_that_is_not_ours_alone_is_never_loaded(owner, mode, tmp_with_old_fallback, planted_so):
    tmp_path = tmp_with_old_fallback
    cache = tmp_path / "cache"
    planted = _plant(cache, planted_so, owner)
    os.chmod(cache, mode)
    got = _load(tmp_path, cache)
    _private_fallback(tmp_path, got)
    reason = "owned by uid 65534" if owner == NOBODY else "writable by group or others"
    assert reason in got["cache"] and str(cache) in got["cache"], got
    assert planted.read_bytes() == planted_so.read_bytes()  # someone else's file: left alone


def test_a_symbolic_link_as_the_cache_folder_is_refused(tmp_with_old_fallback, planted_so):
    tmp_path = tmp_with_old_fallback
    elsewhere = tmp_path / "elsewhere"
    _plant(elsewhere, planted_so)
    (tmp_path / "cache").symlink_to(elsewhere)
    got = _load(tmp_path, tmp_path / "cache")
    _private_fallback(tmp_path, got)
    assert "a symbolic link" in got["cache"], got


def test_a_cache_that_cannot_be_written_falls_back_to_a_private_folder(tmp_with_old_fallback):
    tmp_path = tmp_with_old_fallback
    (tmp_path / "a-file").write_text("not a folder")
    got = _load(tmp_path, tmp_path / "a-file" / "cache")
    _private_fallback(tmp_path, got)
    assert got["cache"] and "a-file" in got["cache"], got


@pytest.mark.parametrize("how", ["overwritten", "symlink"])
def test_a_tampered_library_in_the_cache_is_rebuilt_not_loaded(how, tmp_path, planted_so):
    (tmp_path / "tmp").mkdir()
    cache = tmp_path / "cache"
    first = _load(tmp_path, cache)
    lib = Path(first["path"])
    assert first["loaded"] and lib.parent == cache and first["cache"] is None, first
    assert oct(cache.stat().st_mode & 0o777) == "0o700"
    built = lib.read_bytes()
    sidecar = lib.with_name(lib.name + ".sha256").read_text().strip()
    assert sidecar == hashlib.sha256(built).hexdigest()
    if how == "overwritten":
        lib.write_bytes(planted_so.read_bytes())  # the same file, ours, other bytes
    else:
        lib.unlink()
        lib.symlink_to(planted_so)
    again = _load(tmp_path, cache)
    assert again["loaded"] and Path(again["path"]) == lib and again["cache"] is None, again
    assert not (tmp_path / "marker").exists()
    assert not lib.is_symlink() and hashlib.sha256(lib.read_bytes()).hexdigest() == sidecar  # rebuilt: the same bytes as built
    assert lib.read_bytes() != planted_so.read_bytes()


def test_the_key_covers_the_compiler_and_the_platform(tmp_path, monkeypatch):
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler")
    base = native.library_name()
    assert base == native.library_name() and base.startswith("stepper-") and len(base) == len("stepper-.so") + 16
    wrapper = tmp_path / "cc-wrapper"  # the same compiler under another version string
    wrapper.write_text(f'#!/bin/sh\nif [ "$1" = --version ]; then echo "another compiler 99.1"; exit 0; fi\nexec {cc} "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", str(wrapper))
    assert native.library_name() != base
    monkeypatch.delenv("CC")
    monkeypatch.setattr(native.platform, "machine", lambda: "another-machine")
    assert native.library_name() != base
