"""The C FMUs' shared FMI layer (src/auvsync_c/fmi) and their build, on the probe model of tests/c_models.

The probe moves x by F * h per step (tests/c_models/README.md), so every value read is known exactly:
the layer's get/set through the generated table, two instances of different parameters in one process,
FMU state get/set/serialise, reset, refusals (bounds, causality, token) with their messages, the archive
(validator, sources/ that compile alone, the description equal to the Python FMU's).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from auvsync_orchestrator.fmus import build
from auvsync_orchestrator.fmus.cfmu import compile as cc
from auvsync_orchestrator.fmus.cfmu import description, package

PROBE = Path(__file__).parent / "c_models"
pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def probe_fmus(tmp_path_factory):
    """The probe's C FMUs (FMI 2 and 3, x86-64 Linux only), extracted: {fmi: (fmu, folder, model description)}."""
    out = tmp_path_factory.mktemp("cprobe")
    fmus = {}
    for fmi in (2, 3):
        fmu, missing = package.build_c_fmu(build.specs(fmi)["vehicle"], out, platforms=("x86_64-linux",), models=PROBE)
        assert missing == []
        folder = extract(str(fmu), str(out / f"x{fmi}"))
        fmus[fmi] = (fmu, folder, read_model_description(str(fmu)))
    return fmus


class Log:
    def __init__(self):
        self.messages = []

    def __call__(self, *args):
        self.messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1]))


def _slave(fmus, fmi, name="probe", log=None, library=None, token=None):
    """An instantiated slave of the probe (its messages to ``log``; ``library``: another binary of it; ``token``: another)."""
    _, folder, md = fmus[fmi]
    log = log if log is not None else Log()
    kwargs = dict(unzipDirectory=folder, modelIdentifier="AuvsyncVehicle", instanceName=name, libraryPath=library)
    if fmi == 2:
        slave = FMU2Slave(guid=token or md.guid, **kwargs)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(log)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        slave.instantiate(callbacks=callbacks)
        slave.test_callbacks = (callbacks, callbacks.logger)  # kept alive as long as the slave
    else:
        slave = FMU3Slave(guid=token or md.instantiationToken, **kwargs)
        slave.instantiate(logMessage=log)
    slave.test_log = log
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return slave, vr


def _get(slave, fmi, vrs):
    return slave.getReal(vrs) if fmi == 2 else slave.getFloat64(vrs)


def _set(slave, fmi, vrs, values):
    return slave.setReal(vrs, values) if fmi == 2 else slave.setFloat64(vrs, values)


def _init(slave, fmi):
    if fmi == 2:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    else:
        slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()


@pytest.mark.parametrize("fmi", (2, 3))
def test_validator_passes(probe_fmus, fmi):
    assert validate_fmu(str(probe_fmus[fmi][0])) == []


@pytest.mark.parametrize("fmi", (2, 3))
def test_two_instances_step_with_their_own_parameters(probe_fmus, fmi):
    a, vr = _slave(probe_fmus, fmi, "a")
    b, _ = _slave(probe_fmus, fmi, "b")
    _set(a, fmi, [vr["x0"]], [1.0])
    _set(b, fmi, [vr["x0"]], [-5.0])
    for s in (a, b):
        _init(s, fmi)
    _set(a, fmi, [vr["F"]], [2.0])
    _set(b, fmi, [vr["F"]], [0.5])
    h = 0.25  # exact in binary: x0 + F * k h is exact for these numbers
    for k in range(8):
        a.doStep(k * h, h)
        b.doStep(k * h, h)
    assert _get(a, fmi, [vr["x"], vr["F_applied"]]) == [1.0 + 2.0 * 2.0, 2.0]
    assert _get(b, fmi, [vr["x"], vr["F_applied"]]) == [-5.0 + 0.5 * 2.0, 0.5]
    for s in (a, b):
        s.terminate()
        s.freeInstance()


@pytest.mark.parametrize("fmi", (2, 3))
def test_state_round_trip_and_serialisation(probe_fmus, fmi):
    s, vr = _slave(probe_fmus, fmi)
    _init(s, fmi)
    _set(s, fmi, [vr["F"]], [3.0])
    for k in range(4):
        s.doStep(k * 0.5, 0.5)
    state = s.getFMUstate() if fmi == 2 else s.getFMUState()
    data = s.serializeFMUstate(state) if fmi == 2 else s.serializeFMUState(state)
    for k in range(4, 8):
        s.doStep(k * 0.5, 0.5)
    after = _get(s, fmi, [vr["x"]])
    assert after == [3.0 * 4.0]
    restored = s.deSerializeFMUstate(data) if fmi == 2 else s.deserializeFMUState(data)
    (s.setFMUstate if fmi == 2 else s.setFMUState)(restored)
    assert _get(s, fmi, [vr["x"]]) == [3.0 * 2.0]
    for k in range(4, 8):
        s.doStep(k * 0.5, 0.5)
    assert _get(s, fmi, [vr["x"]]) == after
    (s.freeFMUstate if fmi == 2 else s.freeFMUState)(state)
    (s.freeFMUstate if fmi == 2 else s.freeFMUState)(restored)
    with pytest.raises(Exception, match="status 3"):
        s.deSerializeFMUstate(data[:-1]) if fmi == 2 else s.deserializeFMUState(data[:-1])
    s.freeInstance()


@pytest.mark.parametrize("fmi", (2, 3))
def test_reset_returns_to_the_start_values(probe_fmus, fmi):
    s, vr = _slave(probe_fmus, fmi)
    _set(s, fmi, [vr["x0"]], [7.0])
    _init(s, fmi)
    _set(s, fmi, [vr["F"]], [1.0])
    s.doStep(0.0, 1.0)
    assert _get(s, fmi, [vr["x"]]) == [8.0]
    s.reset()
    assert _get(s, fmi, [vr["x0"], vr["F"], vr["x"]]) == [0.0, 0.0, 0.0]
    _init(s, fmi)
    s.doStep(0.0, 1.0)
    assert _get(s, fmi, [vr["x"]]) == [0.0]
    s.freeInstance()


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_bad_parameter_is_an_error_naming_it_and_the_other_instance_steps(probe_fmus, fmi):
    log = Log()
    bad, vr = _slave(probe_fmus, fmi, "bad", log)
    good, _ = _slave(probe_fmus, fmi, "good")
    with pytest.raises(Exception, match="status 3"):
        _set(bad, fmi, [vr["max_substep"], vr["x0"]], [-1.0, 5.0])  # declared min: the least positive double
    assert any("max_substep = -1.0 is below its bound: max_substep must be > 0" in m for m in log.messages), log.messages
    assert _get(bad, fmi, [vr["max_substep"], vr["x0"]]) == [0.01, 0.0]  # nothing written
    with pytest.raises(Exception, match="status 3"):
        _set(bad, fmi, [vr["Gamma_max"]], [-2.5])
    assert any("Gamma_max = -2.5 is below its bound: Gamma_max must be >= 0.0" in m for m in log.messages), log.messages
    with pytest.raises(Exception, match="status 3"):
        (bad.setInteger if fmi == 2 else bad.setInt64)([vr["current_model"]], [3])
    assert any("current_model = 3 is none of its values: 0 (none), 1 (constant), 2 (gauss_markov)" in m
               for m in log.messages), log.messages
    _set(bad, fmi, [vr["F_min"], vr["F_max"]], [10.0, -10.0])  # each within its bounds, refused by the model
    with pytest.raises(Exception, match="status 3"):
        if fmi == 2:
            bad.setupExperiment(startTime=0.0)
            bad.enterInitializationMode()
        else:
            bad.enterInitializationMode(startTime=0.0)
    assert any("F_min = 10 must be < F_max = -10" in m for m in log.messages), log.messages
    with pytest.raises(Exception, match="status 3"):
        _set(bad, fmi, [vr["x"]], [1.0])
    assert any("x is an output: it cannot be set" in m for m in log.messages)
    with pytest.raises(Exception, match="status 3"):
        _set(bad, fmi, [vr["F"]], [float("nan")])
    assert any("F = nan is not finite" in m for m in log.messages)
    _init(good, fmi)
    _set(good, fmi, [vr["F"]], [1.0])
    good.doStep(0.0, 0.5)
    assert _get(good, fmi, [vr["x"]]) == [0.5]
    for s in (bad, good):
        s.freeInstance()


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_token_of_another_build_is_refused_naming_both(probe_fmus, fmi):
    fmu, folder, md = probe_fmus[fmi]
    token = md.guid if fmi == 2 else md.instantiationToken
    other = "{00000000-0000-0000-0000-000000000000}"
    log = Log()
    with pytest.raises(Exception, match="instantiate"):
        _slave(probe_fmus, fmi, log=log, token=other)
    assert any(other in m and token in m for m in log.messages), log.messages


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_description_declares_the_python_fmus_variables(probe_fmus, fmi, tmp_path):
    """Names, value references, causality, variability, units, starts, bounds, dependencies: as the built Python FMU's."""
    python_fmu = build.build_fmu(build.specs(fmi)["vehicle"], tmp_path, recorded=())

    def variables(fmu):
        with zipfile.ZipFile(fmu) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        out = [dict(v.attrib) | {c.tag: dict(c.attrib) for c in v} for v in root.find("ModelVariables")]
        structure = [dict(u.attrib) for u in root.find("ModelStructure").iter() if u.tag in ("Unknown", "Output", "InitialUnknown")]
        units = ET.tostring(root.find("UnitDefinitions"))
        return out, structure, units, root.find("DefaultExperiment").attrib

    assert variables(probe_fmus[fmi][0]) == variables(python_fmu)
    c_md = read_model_description(str(probe_fmus[fmi][0]))
    assert c_md.coSimulation.needsExecutionTool is False
    assert c_md.coSimulation.canGetAndSetFMUstate and c_md.coSimulation.canSerializeFMUstate
    assert c_md.coSimulation.canBeInstantiatedOnlyOncePerProcess is False


def test_the_token_follows_the_sources(probe_fmus, tmp_path):
    """The same sources build the same token; a changed C source another one."""
    spec = build.specs(2)["vehicle"]
    xml = description.python_description(spec)
    first, _ = package.build_c_fmu(spec, tmp_path / "a", platforms=("x86_64-linux",), python_xml=xml, models=PROBE)
    models = tmp_path / "models"
    shutil.copytree(PROBE, models)
    (models / "vehicle" / "model.c").write_text((PROBE / "vehicle" / "model.c").read_text() + "\n/* changed */\n")
    second, _ = package.build_c_fmu(spec, tmp_path / "b", platforms=("x86_64-linux",), python_xml=xml, models=models)
    tokens = [read_model_description(str(f)).guid for f in (probe_fmus[2][0], first, second)]
    assert tokens[0] == tokens[1] != tokens[2]


@pytest.mark.parametrize("fmi", (2, 3))
def test_sources_compile_alone_to_the_same_outputs(probe_fmus, fmi, tmp_path):
    """sources/ alone, in an empty folder, with cc: a binary that steps to the same outputs as the shipped one."""
    fmu, folder, md = probe_fmus[fmi]
    work = tmp_path / "alone"
    work.mkdir()
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            if name.startswith("sources/"):
                (work / Path(name).name).write_bytes(z.read(name))
    lib = work / "AuvsyncVehicle.so"
    subprocess.run(["cc", *cc.FLAGS, "-shared", "-fPIC", "-I.", "-o", lib.name, *sorted(p.name for p in work.glob("*.c")), "-lm"],
                   cwd=work, check=True)
    results = []
    for library in (None, str(lib)):
        s, vr = _slave(probe_fmus, fmi, "alone", library=library)
        _set(s, fmi, [vr["x0"]], [0.1])
        _init(s, fmi)
        _set(s, fmi, [vr["F"]], [0.3])
        for k in range(10):
            s.doStep(k * 0.1, 0.1)
        results.append(_get(s, fmi, [vr["x"], vr["u"]]))
        s.freeInstance()
    assert results[0] == results[1]
    assert results[0][0] == pytest.approx(0.1 + 0.3, abs=1e-15)


def test_a_missing_cross_compiler_is_named_and_the_rest_built(monkeypatch, tmp_path):
    which = shutil.which
    monkeypatch.setattr(cc.shutil, "which", lambda name: None if name == "x86_64-w64-mingw32-gcc" else which(name))
    spec = build.specs(2)["vehicle"]
    xml = description.python_description(spec)
    fmu, missing = package.build_c_fmu(spec, tmp_path, python_xml=xml, models=PROBE)
    assert missing == ["x86_64-windows"]
    with zipfile.ZipFile(fmu) as z:
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
    assert binaries == ["binaries/linux64/AuvsyncVehicle.so"]
    with pytest.raises(build.BuildError, match=r"x86_64-windows \(x86_64-w64-mingw32-gcc; apt-get install gcc-mingw-w64-x86-64\)"):
        package.build_c_fmu(spec, tmp_path, platforms=("x86_64-windows",), python_xml=xml, models=PROBE)
