"""The distribution: an sdist and a wheel that twine passes, and a wheel that works outside the checkout.

The tree's files (tracked, and new ones not ignored) are copied to a temporary folder and built there
with ``python -m build --no-isolation`` (this venv's setuptools: nothing is downloaded).  The wheel is
installed without its dependencies into a new venv in another temporary folder; the dependencies come
from this venv's site-packages, named by a ``.pth`` file (a plain path: this venv's editable install of
auvsync is not seen there).  Everything then runs from a folder outside the checkout, with the user's
cache moved into the temporary folder.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 600


def _tree_files() -> list[str]:
    done = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"not a git checkout: {done.stderr.strip()}")
    return [f for f in done.stdout.splitlines() if (ROOT / f).is_file()]


def _env(**extra) -> dict:
    # byte-compiling off (PYTHONDONTWRITEBYTECODE) makes setuptools warn; a user's build has it on
    drop = {"PYTHONDONTWRITEBYTECODE", "PYTHONPATH", "PYTHONHOME", "AUVSYNC_FMU_DIR", "VIRTUAL_ENV"}
    return {**{k: v for k, v in os.environ.items() if k not in drop}, **extra}


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> dict:
    """The sdist and the wheel built from a copy of the tree, and what the build printed."""
    tree = tmp_path_factory.mktemp("tree")
    for name in _tree_files():
        target = tree / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)
    out = tree / "dist"
    done = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(tree)], cwd=tree, env=_env(),
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    wheels, sdists = sorted(out.glob("*.whl")), sorted(out.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, sorted(p.name for p in out.iterdir())
    return {"wheel": wheels[0], "sdist": sdists[0], "log": done.stdout + done.stderr}


def test_the_build_prints_no_warning_and_twine_passes_both(dist):
    warnings = [line for line in dist["log"].splitlines() if "warning" in line.lower() or "deprecat" in line.lower()]
    assert warnings == []
    done = subprocess.run([sys.executable, "-m", "twine", "check", "--strict", str(dist["sdist"]), str(dist["wheel"])],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("PASSED") == 2 and "WARNING" not in done.stdout, done.stdout


def test_every_import_name_the_wheel_installs_starts_with_auvsync(dist):
    with zipfile.ZipFile(dist["wheel"]) as z:
        names = z.namelist()
        top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
        info = next(n for n in names if n.endswith(".dist-info/RECORD")).rsplit("/", 1)[0]
        top_level = z.read(f"{info}/top_level.txt").decode().split() if f"{info}/top_level.txt" in names else sorted(top)
    assert top and all(t.startswith("auvsync") for t in top), sorted(top)
    assert all(t.startswith("auvsync") for t in top_level), top_level
    # what a build from the installed copy needs: the C sources, the shim, the built-ins, the report's files
    for needed in ("auvsync_shim/auvsync_shim.c", "auvsync_c/fmi/instance.c", "auvsync_c/core/vehicle_model.h", "auvsync_c/sync/model.c",
                   "auvsync_orchestrator/scenario/builtin/circle.toml", "auvsync_orchestrator/cosim/native/stepper.c",
                   "auvsync_vehicle_fmu/slave.py", "auvsync_fmu_support/declare.py", "auvsync/py.typed"):
        assert needed in names, needed
    with tarfile.open(dist["sdist"]) as t:
        members = t.getnames()
    assert any(m.endswith("/src/fmu_shim/auvsync_shim.c") for m in members) and any(m.endswith("/orchestrator/cli.py") for m in members)


@pytest.fixture(scope="module")
def installed(dist, tmp_path_factory) -> dict:
    """A new venv outside the checkout with the wheel installed; this venv's site-packages for the dependencies."""
    home = tmp_path_factory.mktemp("user")
    env_dir = home / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    done = subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", str(dist["wheel"])], env=_env(),
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    (purelib / "zz_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = home / "work"
    work.mkdir()
    env = _env(HOME=str(home), XDG_CACHE_HOME=str(home / "cache"), PATH=f"{env_dir / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    return {"python": python, "bin": env_dir / "bin", "purelib": purelib, "work": work, "cache": home / "cache", "env": env}


def _in(installed, *cmd, timeout=TIMEOUT):
    return subprocess.run([str(c) for c in cmd], cwd=installed["work"], env=installed["env"], capture_output=True, text=True,
                          timeout=timeout)


def test_the_installed_wheel_runs_builds_into_the_user_cache_and_imports(installed):
    done = _in(installed, installed["python"], "-m", "pip", "check")
    assert done.returncode == 0, done.stdout + done.stderr  # the declared dependencies are all there
    done = _in(installed, installed["bin"] / "auvsync", "run", "circle", "--stop-time", "5")
    assert done.returncode == 0, done.stderr[-3000:]
    fmus = installed["cache"] / "auvsync" / "fmus"
    assert (fmus / "AuvsyncVehicle.fmu").is_file() and (fmus / "AuvsyncController.fmu").is_file(), done.stderr
    assert "results: out/results.parquet, out/summary.json" in done.stdout
    assert (installed["work"] / "out" / "summary.json").is_file()
    done = _in(installed, installed["bin"] / "auvsync", "build", "--vehicles", "3")
    assert done.returncode == 0, done.stderr[-3000:]
    assert [Path(p) for p in done.stdout.split()] == [fmus / "AuvsyncVehicle.fmu", fmus / "AuvsyncController.fmu", fmus / "AuvsyncSync3.fmu"]
    # nothing written into the install
    assert not (installed["purelib"] / "fmus").exists() and not (installed["purelib"].parent / "fmus").exists()
    script = ("import auvsync, auvsync_orchestrator, sys\n"
              "assert not auvsync_orchestrator.__file__.startswith(sys.argv[1]), auvsync_orchestrator.__file__\n"
              "r = auvsync.run('circle', stop_time=2, out='api')\n"
              "print(auvsync.__version__, auvsync.default_fmu_dir(), r.summary['final']['u'][0])\n")
    done = _in(installed, installed["python"], "-c", script, ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    version, fmu_dir, u = done.stdout.split()
    assert Path(fmu_dir) == fmus and abs(float(u) - 1.0) < 1e-3


def test_no_generic_import_name_is_installed(installed):
    generic = ("orchestrator", "fmu_support", "vehicle_fmu", "controller_fmu", "sync_fmu")
    present = sorted(p.name for p in installed["purelib"].iterdir() if p.name in generic or p.name.split(".")[0] in generic)
    assert present == []
    done = _in(installed, installed["python"], "-c", "import importlib.util as u; print([n for n in %r if u.find_spec(n)])" % (generic,))
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stdout + done.stderr
    done = _in(installed, installed["python"], "-m", "auvsync", "--version")
    assert done.returncode == 0 and done.stdout.startswith("auvsync "), done.stdout + done.stderr
