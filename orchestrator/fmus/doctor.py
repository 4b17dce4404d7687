"""What a machine needs to run our FMUs inside another FMI tool, checked: findings, each ok or failing with its fix.

:func:`examine` looks at each FMU file (one of ours, or any container FMU:
ours, fmpy's format, fmu-manipulation-toolbox's, whose nested FMUs are
looked at too, :mod:`.contents`) and returns :class:`Finding` s:

* ``fmu`` (a note): the FMU's path and FMI version, modelIdentifier and
  model name; findings name an FMU by its file name, or by its path from
  the common folder when two share a name (:func:`labels`);
* ``file``: a path that does not exist or is not a zip archive (reported,
  and the other files still examined);
* ``container``: the FMUs inside a container, and a component folder it
  names that holds none;
* ``libpython``: which libpython the loader shim (``src/fmu_shim``) will
  load in a host that is not Python, and which interpreter it names as
  Python's program name, and from which source - its own order, reproduced
  by :mod:`.shim_order`: the environment variable ``AUVSYNC_FMU_PYTHON``
  (and ``AUVSYNC_FMU_LIBPYTHON``), else the interpreter the FMU records in
  its ``binaries/<platform>/<id>.shim.cfg`` (only when built with
  ``--python PATH``), else the user's file that ``auvsync build`` writes
  (:mod:`.user_python`), else the soname compiled into the shim on the
  library search path; and that interpreter's version;
* ``modules``: the FMU's own Python modules (its ``resources/``) import in
  that interpreter, in a fresh process;
* ``c host``: the FMU's binary loads and instantiates (and takes one step)
  in a fresh non-Python process: the project's C host
  (``tests/c_host/fmi2_host.c``, or ``fmi3_host.c`` for an FMI 3 FMU, compiled here with the machine's ``cc``);
* ``self-contained`` (a C FMU of ``auvsync build --impl c``): it needs nothing
  of the host, run to prove it under an empty environment (:mod:`.doctor_c`);
  for a container the container's own binary, which loads its nested FMUs;
* ``platforms``: which platform binaries the FMU carries, each labelled by
  what it is (:func:`~.contents.binary_kind`);
* ``note``: per tool (ok is None: information, not a verdict).

:func:`would_load` is the verdict: no finding failing.  Nothing here prints.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .archive import safe_extract
from .contents import binary_kind, nested_fmus
from .doctor_c import check_self_contained, is_c_fmu
from .shim_order import PythonChoice, libpython_from_exe, shim_choice  # noqa: F401 (re-exported)

#: the project's C host (a stand-in for Simulink, Dymola, OMSimulator: dlopen with RTLD_LOCAL)
C_HOST_SOURCE = Path(__file__).resolve().parents[2] / "tests" / "c_host" / "fmi2_host.c"
#: its FMI 3.0 twin, for FMI 3 FMUs
C_HOST3_SOURCE = C_HOST_SOURCE.with_name("fmi3_host.c")
_SONAME = re.compile(rb"libpython3\.\d+\.so\.1\.0")
_VERSION_OF_LIB = re.compile(r"libpython(3\.\d+)")
_TIMEOUT = 120.0  # [s] for each child process (an interpreter start, a C host run)


class DoctorError(ValueError):
    """An FMU file that cannot be examined at all (not a file, not an FMU)."""


@dataclass(frozen=True)
class Finding:
    """One checked item: ``ok`` True (ok), False (failing: ``fix`` says what to do) or None (a note)."""

    subject: str  # the FMU file name ("" for the machine)
    item: str  # "libpython", "modules", "c host", "platforms", "note"
    ok: bool | None
    message: str
    fix: str = ""

    def line(self) -> str:
        mark = {True: "ok     ", False: "FAILING", None: "note   "}[self.ok]
        where = f"{self.subject}: " if self.subject else ""
        return f"{mark} {where}{self.item}: {self.message}" + (f"\n        fix: {self.fix}" if self.fix else "")


def would_load(findings) -> bool:
    """True when no finding is failing."""
    return not any(f.ok is False for f in findings)


# --- the checks of one FMU --------------------------------------------------------------------


def _interpreter_version(exe: str, env) -> tuple[str, str]:
    """(version, error) of ``exe``."""
    try:
        done = subprocess.run([exe, "-c", "import sys; print('%d.%d.%d' % sys.version_info[:3])"], capture_output=True,
                              text=True, env=dict(env), timeout=_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as err:
        return "", str(err)
    return (done.stdout.strip(), "") if done.returncode == 0 else ("", done.stderr.strip()[-300:])


_IMPORT = ("import sys; sys.path.insert(0, sys.argv[1]); import importlib; importlib.import_module(sys.argv[3]); "
           "importlib.import_module(sys.argv[2])")


def _linux_binaries(md) -> str:
    """The folder of an FMU's Linux binary: ``linux64`` (FMI 2), ``x86_64-linux`` (FMI 3)."""
    return "x86_64-linux" if md.fmiVersion.startswith("3") else "linux64"


def _check_python(name, folder: Path, md, env) -> list:
    out = []
    ident = md.coSimulation.modelIdentifier
    binaries = _linux_binaries(md)
    shim = folder / "binaries" / binaries / f"{ident}.so"
    inner = folder / "binaries" / binaries / f"{ident}_pythonfmu.so"
    if not inner.is_file():
        return out  # not one of our shimmed pythonfmu FMUs: its own binary is the c host check's business
    found = _SONAME.search(shim.read_bytes()) if shim.is_file() else None
    if found is None:
        return [Finding(name, "libpython", False, f"binaries/{binaries}/{ident}.so names no libpython3.X.so.1.0: not "
                        "auvsync's loader shim", "rebuild the FMU with auvsync build")]
    soname = found.group(0).decode()
    cfg = folder / "binaries" / binaries / f"{ident}.shim.cfg"
    choice = shim_choice(cfg.read_text(errors="replace") if cfg.is_file() else "", soname, env)
    for message, fix in choice.problems:
        out.append(Finding(name, "libpython", False, message, fix))
    if choice.libpython:
        version, err = _interpreter_version(choice.executable, env) if choice.executable else ("", "no interpreter found")
        lib_version = _VERSION_OF_LIB.search(os.path.basename(choice.libpython))
        if not version:
            out.append(Finding(name, "libpython", False, f"{choice.libpython} (via {choice.how}); its interpreter "
                               f"{choice.executable or '(none)'} does not start: {err}",
                               "set AUVSYNC_FMU_PYTHON=/path/to/python3 of the same installation"))
        elif lib_version and not version.startswith(lib_version.group(1) + "."):
            out.append(Finding(name, "libpython", False, f"{choice.libpython} is Python {lib_version.group(1)} but the "
                               f"interpreter {choice.executable} is {version}",
                               "point AUVSYNC_FMU_PYTHON (and AUVSYNC_FMU_LIBPYTHON) at one installation"))
        else:
            out.append(Finding(name, "libpython", True, f"{choice.libpython} (via {choice.how}), interpreter "
                               f"{choice.executable}, Python {version}"))
            out.append(_check_modules(name, folder, choice.executable, env, "pythonfmu3" if md.fmiVersion.startswith("3") else "pythonfmu.fmi2slave"))
    return out


def _check_modules(name, folder: Path, exe: str, env, slave_package: str = "pythonfmu.fmi2slave") -> Finding:
    try:
        module = (folder / "resources" / "slavemodule.txt").read_text().strip()
    except OSError:
        return Finding(name, "modules", False, "no resources/slavemodule.txt: not a pythonfmu FMU", "rebuild it with auvsync build")
    try:
        done = subprocess.run([exe, "-c", _IMPORT, str(folder / "resources"), module, slave_package], capture_output=True, text=True,
                              env=dict(env), timeout=_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as err:
        return Finding(name, "modules", False, f"{exe} could not be run: {err}", "set AUVSYNC_FMU_PYTHON=/path/to/python3")
    if done.returncode:
        last = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
        return Finding(name, "modules", False, f"{module} does not import in {exe}: {last}",
                       "use a Python that has what the FMU imports (AUVSYNC_FMU_PYTHON), or install it there")
    return Finding(name, "modules", True, f"{module} and {slave_package.split('.')[0]} import in {exe}")


def compile_c_host(tmp: Path, fmi: int = 2) -> tuple[Path | None, str]:
    """The C host of FMI version ``fmi`` (2 or 3) compiled into ``tmp``: (its path, "") or (None, why not)."""
    source = C_HOST3_SOURCE if fmi == 3 else C_HOST_SOURCE
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None, "no C compiler (cc) to build the C host"
    if not source.is_file():
        return None, f"{source} is missing (an installed copy without the repository's tests/)"
    out = tmp / source.stem
    done = subprocess.run([cc, "-O1", "-o", str(out), str(source), "-ldl"], capture_output=True, text=True,
                          timeout=_TIMEOUT)
    return (out, "") if done.returncode == 0 else (None, f"cc failed: {done.stderr.strip()[-300:]}")


def _c_host_command(name, folder: Path, md, host: Path, tmp: Path, step: float) -> list[str]:
    """The command line of the C host that loads the FMU, steps it once and reads up to four of its scalar outputs."""
    if md.fmiVersion.startswith("3"):
        outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Float64" and not v.dimensions][:4]
        return [str(host), str(folder), md.coSimulation.modelIdentifier, md.guid, "1", repr(step)] + [f"g:{v.valueReference}:1" for v in outs]
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"][:4]
    spec = tmp / f"{name}.spec"
    spec.write_text(f"instances 1\nstep {step!r}\ninputs 0\noutputs {len(outs)} "
                    + " ".join(str(v.valueReference) for v in outs) + "\nrow\n")
    return [str(host), str(folder), str(spec)]


def _check_c_host(name, folder: Path, md, hosts, tmp: Path, env) -> Finding:
    host, host_why = hosts(3 if md.fmiVersion.startswith("3") else 2)
    if host is None:
        return Finding(name, "c host", None, f"not run: {host_why}", "apt-get install gcc to let doctor run it")
    binaries = _linux_binaries(md)
    if not (folder / "binaries" / binaries).is_dir():
        return Finding(name, "c host", False, f"no binaries/{binaries}: nothing to load on Linux", "rebuild it on Linux")
    step = (md.defaultExperiment.stepSize if md.defaultExperiment and md.defaultExperiment.stepSize else None) or 0.01
    command = _c_host_command(name, folder, md, host, tmp, float(step))
    child_env = {k: v for k, v in env.items() if k != "LD_PRELOAD"}  # the host must find libpython by itself
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=child_env, timeout=_TIMEOUT)
    except subprocess.TimeoutExpired:
        return Finding(name, "c host", False, f"the C host did not finish in {_TIMEOUT:g} s", "AUVSYNC_SHIM_DEBUG=1 shows where it hangs")
    if done.returncode:
        lines = [ln for ln in done.stderr.strip().splitlines() if ln.strip()]
        return Finding(name, "c host", False, f"load/instantiate/step failed in a fresh C process (exit {done.returncode}): "
                       + (" | ".join(lines[-3:]) or "(no message)")[-400:],
                       "run again with AUVSYNC_SHIM_DEBUG=1 to see the shim's choices; set AUVSYNC_FMU_PYTHON")
    return Finding(name, "c host", True, "loads, instantiates and takes one step in a fresh C process (dlopen RTLD_LOCAL, "
                   "no LD_PRELOAD)")


def _check_platforms(name, folder: Path, md) -> Finding:
    binaries = folder / "binaries"
    platforms = sorted(p.name for p in binaries.iterdir() if p.is_dir() and any(p.iterdir())) if binaries.is_dir() else []
    here = {"linux": "linux64", "win32": "win64", "darwin": "darwin64"}.get(sys.platform, sys.platform)
    if md.fmiVersion.startswith("3"):
        here = {"linux": "x86_64-linux", "win32": "x86_64-windows"}.get(sys.platform, here)
    notes = []
    for platform in platforms:
        kinds = {}
        for f in sorted((binaries / platform).iterdir()):
            if f.is_file():
                kinds.setdefault(binary_kind(f), []).append(f.name)
        notes.append(f"{platform}: " + ", ".join(f"{' + '.join(files)} is {kind}" for kind, files in kinds.items()))
    msg = f"carries {', '.join(platforms) or 'no binaries'}" + (f" ({'; '.join(notes)})" if notes else "")
    if here not in platforms:
        return Finding(name, "platforms", False, msg + f"; none for this platform ({here})", "build the FMU on this platform")
    return Finding(name, "platforms", True, msg)


def _check_own(name, folder: Path, md, hosts, tmp, env, nested: bool, where: str) -> list:
    """The checks of one FMU by its own model description (not its nested FMUs)."""
    kinds = " and ".join(k for k, i in (("Co-Simulation", md.coSimulation), ("Model Exchange", md.modelExchange)) if i)
    ident = (md.coSimulation or md.modelExchange).modelIdentifier if kinds else "-"
    out = [Finding(name, "fmu", None, f"{where}: FMI {md.fmiVersion} {kinds or '(no interface)'}, "
                   f"modelIdentifier {ident}, model {md.modelName}")]
    if md.coSimulation is None:
        return out + [Finding(name, "model description", False, "no Co-Simulation interface", "rebuild the FMU (auvsync build)")]
    out.append(_check_platforms(name, folder, md))
    out += _check_python(name, folder, md, env)
    if not nested:
        out.append(_check_c_host(name, folder, md, hosts, tmp, env))
        if is_c_fmu(folder):
            ok, message, fix = check_self_contained(name, folder, md, tmp)
            out.append(Finding(name, "self-contained", ok, message, fix))
    return out


def _examine_folder(name, folder: Path, hosts, tmp, env, nested: bool, where: str = "") -> list:
    """The findings of the extracted FMU ``folder`` and of every FMU inside it (looked at even when its own
    model description is broken)."""
    from fmpy import read_model_description

    where = where or str(folder)
    try:
        md = read_model_description(str(folder / "modelDescription.xml"))
    except Exception as err:  # fmpy raises bare Exceptions for a broken description
        out = [Finding(name, "model description", False, f"cannot be read: {err}", "rebuild the FMU (auvsync build)")]
    else:
        out = _check_own(name, folder, md, hosts, tmp, env, nested, where)
    scratch = Path(tempfile.mkdtemp(prefix="nested-", dir=tmp))
    inside, problems = nested_fmus(folder, scratch)
    for problem in problems:
        out.append(Finding(name, "container", False, problem, "rebuild the container FMU"))
    if inside:
        out.append(Finding(name, "container", True, f"holds {len(inside)} FMU(s): {', '.join(label for label, _ in inside)}; "
                           "each is checked below"))
    for label, sub in inside:
        out += _examine_folder(f"{name}/{label}", sub, hosts, tmp, env, nested=True, where=f"{where}!/resources/{label}")
    return out


def _notes() -> list:
    return [
        Finding("", "note", None, "Windows: our FMUs' win64 binary is pythonfmu's, without the shim: it needs python3.dll "
                "from PATH (plain pythonfmu needs only that DLL), so the Python the FMU needs must be first on PATH in the tool's environment "
                "(PythonFMU issue #110)"),
        Finding("", "note", None, "Simulink: 'Configuration Parameters > Diagnostics > FMU Import blocks' (parameter "
                "DebugExecutionForFMUViaOutOfProcess='on') runs the FMU binary in a separate process, so an FMU's Python "
                "cannot crash MATLAB (MathWorks documentation, 'FMU Import blocks')"),
        Finding("", "note", None, "a tool that bundles its own Python and has it loaded already: the shim reuses the "
                "libpython already in the process (src/fmu_shim), so the FMU runs in THAT interpreter and its modules "
                "must import there; run the tool out of process, or check with AUVSYNC_FMU_PYTHON set to its python"),
    ]


def labels(paths) -> list:
    """How the findings name each FMU file: its file name, or (when two share one) its path from their common folder."""
    names = [p.name for p in paths]
    if len(set(names)) == len(names):
        return names
    common = Path(os.path.commonpath([str(p.resolve().parent) for p in paths]))
    return [p.name if names.count(p.name) == 1 else p.resolve().relative_to(common).as_posix() for p in paths]


def _unreadable(path: Path) -> str:
    """Why ``path`` cannot be examined as an FMU ("" when it can)."""
    if not path.exists():
        return "does not exist"
    if not path.is_file():
        return "is not a file"
    if not zipfile.is_zipfile(path):
        return "is not an FMU (not a zip archive)"
    return ""


def check_paths(fmus) -> None:
    """Raise :class:`DoctorError` for the first of ``fmus`` that cannot be examined (a named file that is bad input)."""
    for p in map(Path, fmus):
        why = _unreadable(p)
        if why:
            raise DoctorError(f"{p}: {why}")


def examine(fmus, env=None, names=None) -> list:
    """The findings for the FMU files ``fmus`` on this machine with environment ``env`` (default: this process's).

    Every file is reported: one that does not exist or is not a zip archive
    is a failing ``file`` finding, and the others are still examined.
    ``names``: how the findings name each file (default :func:`labels`).
    """
    env = dict(os.environ if env is None else env)
    paths = [Path(f) for f in fmus]
    names = list(names) if names is not None else labels(paths)
    findings = []
    with tempfile.TemporaryDirectory(prefix="auvsync-doctor-") as tmp:
        tmp = Path(tmp)
        compiled: dict = {}

        def hosts(fmi: int):  # the C host of each FMI version, compiled when first needed
            if fmi not in compiled:
                compiled[fmi] = compile_c_host(tmp, fmi)
            return compiled[fmi]

        for k, (p, name) in enumerate(zip(paths, names)):
            why = _unreadable(p)
            if why:
                findings.append(Finding(name, "file", False, f"{p} {why}", "name an FMU file (auvsync build writes them)"))
                continue
            folder = tmp / f"fmu{k}"
            try:
                safe_extract(p, folder)
            except (zipfile.BadZipFile, ValueError, OSError) as err:
                findings.append(Finding(name, "archive", False, f"cannot be extracted: {err}", "rebuild the FMU"))
                continue
            findings += _examine_folder(name, folder, hosts, tmp, env, nested=False, where=str(p))
    return findings + _notes()
