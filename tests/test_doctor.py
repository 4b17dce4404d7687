"""auvsync doctor: what a machine needs to run our FMUs inside another tool, each item ok or failing with its fix."""

from __future__ import annotations

import os
import re
import subprocess
import zipfile

import pytest

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.fmus.doctor import compile_c_host, examine, libpython_from_exe, shim_choice, would_load


def _doctor(capsys, *argv):
    code = main(["doctor", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_exit_0_here_with_every_item_ok(fmu_dir, capsys, monkeypatch):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    code, out, _ = _doctor(capsys, "--dir", fmu_dir)
    assert code == 0, out
    names = sorted(p.name for p in fmu_dir.glob("*.fmu"))
    for name in names:
        for item in ("platforms", "libpython", "modules", "c host"):
            assert re.search(rf"^ok +{re.escape(name)}: {item}: ", out, re.M), (name, item, out)
    assert "FAILING" not in out and "python3.dll" in out and "DebugExecutionForFMUViaOutOfProcess" in out


def test_the_libpython_it_names_is_the_one_the_shim_loads(fmu_dir, tmp_path, monkeypatch):
    """The doctor's reading of the shim's order against the shim itself (AUVSYNC_SHIM_DEBUG=1 in the C host)."""
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    findings = [f for f in examine([fmu_dir / "AuvsyncVehicle.fmu"]) if f.item == "libpython"]
    assert len(findings) == 1 and findings[0].ok
    predicted = findings[0].message.split(" ")[0]
    host, why = compile_c_host(tmp_path)
    if host is None:
        pytest.skip(why)
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(fmu_dir / "AuvsyncVehicle.fmu") as z:
        z.extractall(folder)
    spec = tmp_path / "spec"
    spec.write_text("instances 1\nstep 0.01\ninputs 0\noutputs 0\n")
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "AUVSYNC_FMU_PYTHON")}
    done = subprocess.run([str(host), str(folder), str(spec)], capture_output=True, text=True,
                          env={**env, "AUVSYNC_SHIM_DEBUG": "1"}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    loaded = re.search(r"loaded (\S+) RTLD_GLOBAL", done.stderr)
    assert loaded and loaded.group(1) == predicted, done.stderr[-2000:]


def test_python_pointing_at_nothing_exits_1_naming_the_variable(fmu_dir, capsys, monkeypatch, tmp_path):
    missing = tmp_path / "no" / "python3"
    monkeypatch.setenv("AUVSYNC_FMU_PYTHON", str(missing))
    code, out, _ = _doctor(capsys, fmu_dir / "AuvsyncVehicle.fmu")
    assert code == 1
    failing = [line for line in out.splitlines() if line.startswith("FAILING")]
    assert failing and all("AUVSYNC_FMU_PYTHON" in line for line in failing) and str(missing) in failing[0]
    assert "fix: point AUVSYNC_FMU_PYTHON at a python3" in out


def _broken_copy(fmu, out):
    """``fmu`` with its slave module made to import a module that does not exist."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        module = src.read("resources/slavemodule.txt").decode().strip()
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == f"resources/{module}.py":
                data += b"\nimport auvsync_no_such_module  # noqa\n"
            dst.writestr(info, data)
    return out


def test_a_broken_fmu_fails_with_the_missing_module_named(fmu_dir, capsys, monkeypatch, tmp_path):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    broken = _broken_copy(fmu_dir / "AuvsyncVehicle.fmu", tmp_path / "Broken.fmu")
    code, out, _ = _doctor(capsys, broken, fmu_dir / "AuvsyncController.fmu")
    assert code == 1
    assert re.search(r"^FAILING Broken.fmu: modules: .*No module named 'auvsync_no_such_module'", out, re.M), out
    assert re.search(r"^FAILING Broken.fmu: c host: ", out, re.M), out
    assert re.search(r"^ok +AuvsyncController.fmu: c host: ", out, re.M), out  # the good one still passes


def test_a_container_fmu_is_checked_with_the_fmus_inside(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    out = tmp_path / "Line.fmu"
    assert main(["export-fmu", "line", str(out), "--fmus", str(fmu_dir)]) == 0
    findings = examine([out])
    assert would_load(findings)
    subjects = {f.subject for f in findings if f.ok}
    assert {"Line.fmu", "Line.fmu/AuvsyncVehicle", "Line.fmu/AuvsyncController"} <= subjects
    assert any(f.subject == "Line.fmu" and f.item == "c host" and f.ok for f in findings)


def test_the_shims_order_of_interpreters(tmp_path):
    soname = "libpython3.11.so.1.0"
    base = tmp_path / "base"
    (base / "bin").mkdir(parents=True)
    (base / "lib64").mkdir()
    (base / "lib64" / soname).write_text("")
    (base / "bin" / "python3.11").write_text("")
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "pyvenv.cfg").write_text(f"  home = {base / 'bin'}  \nversion = 3.11.7\n")
    (venv / "bin" / "python").write_text("")
    # a venv: its pyvenv.cfg home, one level above the executable; the libpython under lib64
    assert libpython_from_exe(str(venv / "bin" / "python"), soname) == str(base / "lib64" / soname)
    # no venv: the real prefix of the executable (through a symlink)
    os.symlink(base / "bin" / "python3.11", tmp_path / "py")
    assert libpython_from_exe(str(tmp_path / "py"), soname) == str(base / "lib64" / soname)
    assert libpython_from_exe(str(tmp_path / "nothing"), soname) == ""
    cfg = f"# comment\nexecutable={venv / 'bin' / 'python'}\nlibpython={base / 'lib64' / soname}\n"
    chosen = shim_choice(cfg, soname, {})
    assert (chosen.executable, chosen.libpython, chosen.how, chosen.source, chosen.problems) == (
        str(venv / "bin" / "python"), str(base / "lib64" / soname), "the FMU's .shim.cfg", "fmu", ())
    # AUVSYNC_FMU_PYTHON wins over the .shim.cfg, and AUVSYNC_FMU_LIBPYTHON over the derived libpython
    other = tmp_path / "other.so.1.0"
    other.write_text("")
    chosen = shim_choice(cfg, soname, {"AUVSYNC_FMU_PYTHON": str(tmp_path / "py"), "AUVSYNC_FMU_LIBPYTHON": str(other)})
    assert (chosen.executable, chosen.libpython, chosen.how) == (str(tmp_path / "py"), str(other), "AUVSYNC_FMU_PYTHON")
    # a recorded interpreter that is gone is passed over, and said so; no user file: the soname on the search path
    gone = shim_choice("executable=/gone/python\nlibpython=/gone/libpython3.11.so.1.0\n", soname, {"LD_LIBRARY_PATH": str(base / "lib64")})
    assert gone.libpython == str(base / "lib64" / soname) and gone.source == "search" and not gone.problems
    assert "/gone/python is not on this machine" in gone.how and "no user file" in gone.how
    assert gone.executable == str(base / "bin" / "python3.11")  # <prefix>/bin/python3.X of the libpython loaded
    # the user file (XDG_CONFIG_HOME, else HOME/.config): after the FMU's own record, before the search path
    (tmp_path / "cfg" / "auvsync").mkdir(parents=True)
    user = tmp_path / "cfg" / "auvsync" / "fmu-python3.11.cfg"
    user.write_text(f"executable={venv / 'bin' / 'python'}\nlibpython={base / 'lib64' / soname}\n")
    env = {"XDG_CONFIG_HOME": str(tmp_path / "cfg"), "HOME": "/nowhere"}
    chosen = shim_choice("token={x}\n", soname, env)
    assert (chosen.executable, chosen.libpython, chosen.source) == (str(venv / "bin" / "python"), str(base / "lib64" / soname), "user")
    assert chosen.how == f"the user file {user}"
    assert shim_choice("executable=/gone/python\n", soname, env).how == \
        f"the user file {user}; the FMU's recorded /gone/python is not on this machine"
    assert shim_choice(cfg, soname, env).source == "fmu"
    assert shim_choice("", soname, {"HOME": str(tmp_path / "cfg" / "..")}).source == "search"  # $HOME/.config/... is not there
    user.write_text("executable=/gone/python\n")
    stale = shim_choice("", soname, {**env, "LD_LIBRARY_PATH": str(base / "lib64")})
    assert stale.source == "search" and f"{user} names no Python of this machine" in stale.how


def test_not_an_fmu_is_bad_input(tmp_path, capsys):
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    code, _, err = _doctor(capsys, junk)
    assert code == 2 and "junk.fmu" in err
    code, _, err = _doctor(capsys, "--dir", tmp_path / "empty_nothing")
    assert code == 2 and "empty_nothing: does not exist" in err
    code, _, err = _doctor(capsys, tmp_path / "gone.fmu")
    assert code == 2 and "gone.fmu: does not exist" in err
    (tmp_path / "empty").mkdir()
    code, _, err = _doctor(capsys, "--dir", tmp_path / "empty")
    assert code == 2 and "no .fmu files" in err



def test_an_fmi3_fmu_is_checked_as_an_fmi2_one(fmi3_dir):
    """An FMI 3 FMU gets every item: its shim's libpython, its modules with pythonfmu3, and the FMI 3 C host."""
    findings = examine([fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"])
    items = {f.item: f for f in findings if f.item not in ("note", "fmu")}
    assert set(items) == {"platforms", "libpython", "modules", "c host"}, sorted(items)
    assert all(f.ok for f in items.values()), [f.line() for f in items.values()]
    assert [f.message for f in findings if f.item == "fmu"][0].endswith("FMI 3.0 Co-Simulation, modelIdentifier AuvsyncVehicle, model AuvsyncVehicle")
    assert "pythonfmu3" in items["modules"].message and "x86_64-linux" in items["platforms"].message
    # and a Python that cannot be found fails it as it fails an FMI 2 FMU
    broken = examine([fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"], env={**os.environ, "AUVSYNC_FMU_PYTHON": "/nonexistent/python3"})
    assert not would_load(broken)
    assert any(f.ok is False and "AUVSYNC_FMU_PYTHON" in f.message for f in broken)
