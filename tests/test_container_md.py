"""The container FMU's model description says what it is: identity, units, types, parameters, algorithm, step rule.

Cross-checks: a parameter the scenario leaves at its default, set through
the container, moves the run exactly as our master moves with the scenario
that sets it; the container's units are the nested FMUs' own.
"""

from __future__ import annotations

import zipfile
from datetime import datetime, timezone

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

import auvsync
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.fmus.container import export_container, plan
from auvsync_orchestrator.fmus.container_md import identity
from auvsync_orchestrator.fmus.system import fmu_paths
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario


@pytest.fixture(scope="module")
def case1(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("container_md") / "Case1.fmu"
    assert main(["export-fmu", "case1", str(out), "--fmus", str(fmu_dir)]) == 0
    return out


def _nested(fmu_dir, n=4):
    paths = fmu_paths(fmu_dir, n)
    return {role: read_model_description(str(p)) for role, p in paths.items()}


def test_identity_is_derived_from_what_it_holds(case1, fmu_dir, tmp_path):
    md = read_model_description(str(case1))
    ident = md.coSimulation.modelIdentifier
    assert ident.startswith("auvsync_case1_") and len(ident) == len("auvsync_case1_") + 8 and ident != "container_fmu"
    assert md.guid.startswith("{") and md.guid[15] == "5"  # a name-based (version 5) UUID, not a random or time one
    stamp = datetime.strptime(md.generationDateAndTime, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)
    assert abs((datetime.now(timezone.utc) - stamp).total_seconds()) < 3600
    again = export_container(load_scenario("case1"), tmp_path / "again.fmu", fmu_dir)
    md2 = read_model_description(str(again))
    assert (md2.guid, md2.coSimulation.modelIdentifier) == (md.guid, ident)  # the same at every export
    changed = auvsync.load_scenario("case1").replace({"gains.k1": 0.7}).spec
    other = read_model_description(str(export_container(changed, tmp_path / "other.fmu", fmu_dir)))
    assert other.guid != md.guid and other.coSimulation.modelIdentifier != ident
    p = plan(load_scenario("case1"), fmu_paths(fmu_dir, 4))
    assert identity(p, load_scenario("case1"), 2) != identity(p, load_scenario("case1"), 3)  # FMI 2 and 3 containers differ


def test_units_and_types_are_the_nested_ones(case1, fmu_dir):
    md = read_model_description(str(case1))
    nested = _nested(fmu_dir)
    defs = {u.name: u for u in md.unitDefinitions}
    by_model = {m.modelName: {v.name: v for v in m.modelVariables} for m in nested.values()}
    sc = load_scenario("case1")
    model_of = {v.name: nested["vehicle"].modelName for v in sc.vehicles}
    model_of.update({f"{v.name}_ctrl": nested["controller"].modelName for v in sc.vehicles})
    model_of["sync"] = nested["sync"].modelName
    checked = 0
    for v in md.modelVariables:
        inst, name = v.name.split(".", 1)
        src = by_model[model_of[inst]][name]
        assert (v.unit, v.min, v.max) == (src.unit, src.min, src.max), v.name
        assert (v.declaredType and v.declaredType.name) == (src.declaredType and src.declaredType.name), v.name
        if v.type == "Real":
            assert v.unit in defs, v.name
            checked += 1
    assert checked > 400
    for m in nested.values():  # each nested unit definition, with its base-unit exponents
        for u in m.unitDefinitions:  # (a unit without integer SI exponents has no BaseUnit: none in the container either)
            assert _exponents(defs[u.name].baseUnit) == _exponents(u.baseUnit), u.name
    with zipfile.ZipFile(case1) as z:
        xml = z.read("modelDescription.xml").decode()
    assert "canHandleMultipleSetPerTimeInstant" not in xml and "Jacobi" not in xml
    assert "Gauss-Seidel" in md.description and "dependency order" in md.description
    assert "whole multiple of the fixed step h = 0.01 s" in md.description


def _exponents(base):
    return None if base is None else [getattr(base, f) for f in ("kg", "m", "s", "A", "rad", "factor")]


def test_auvsync_validate_passes_both_containers(case1, fmu_dir, tmp_path, capsys):
    folder = tmp_path / "containers"
    folder.mkdir()
    (folder / "Case1.fmu").write_bytes(case1.read_bytes())
    assert main(["export-fmu", "case1", str(folder / "Case1_fmi3.fmu"), "--fmi", "3", "--fmus", str(fmu_dir)]) == 0
    capsys.readouterr()
    assert main(["validate", str(folder)]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert out.count("no problems") == 2, out


def test_a_default_parameter_is_reachable_and_acts_as_our_master_says(case1, fmu_dir):
    """The current's parameters (left at their defaults by case1) set through the container = our master with that current."""
    base = load_scenario("case1")
    with_current = auvsync.load_scenario("case1").replace({"environment.current.speed": 0.2,
                                                           "environment.current.direction": 1.0}).spec
    h, stop = base.experiment.step_size, 2.0
    start = {}
    for v in base.vehicles:
        start.update({f"{v.name}.current_model": 1, f"{v.name}.current_speed": 0.2, f"{v.name}.current_direction": 1.0})
    res = simulate_fmu(str(case1), stop_time=stop, step_size=h, output_interval=h, start_values=start)
    ours = run_cosim(with_current, fmu_dir, "gauss-seidel", stop, h)
    names = list(ours.names)
    worst = max(float(np.max(np.abs(res[c] - ours.values[:, names.index(c)]))) for c in res.dtype.names[1:])
    assert worst <= 1e-9
    plain = simulate_fmu(str(case1), stop_time=stop, step_size=h, output_interval=h)
    assert float(np.max(np.abs(plain["auv1.x"] - res["auv1.x"]))) > 0.05  # the current did move the fleet


def test_the_step_rule_it_states_holds(case1, fmu_dir):
    h = 0.01
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        simulate_fmu(str(case1), stop_time=0.1, step_size=h, output_interval=0.015)
    res = simulate_fmu(str(case1), stop_time=1.0, step_size=h, output_interval=2 * h)
    ours = run_cosim(load_scenario("case1"), fmu_dir, "gauss-seidel", 1.0, h)
    names = list(ours.names)
    assert np.max(np.abs(res["time"] - ours.time[::2])) <= 1e-12
    for c in ("auv1.x", "auv4.y", "sync.u_d_2"):
        assert float(np.max(np.abs(res[c] - ours.values[::2, names.index(c)]))) <= 1e-9, c


def test_binaries_only_for_the_platforms_of_the_fmus_inside(case1, fmu_dir, tmp_path):
    from auvsync_orchestrator.fmus.container import ContainerError

    with zipfile.ZipFile(case1) as z:
        platforms = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
    assert platforms == {"linux64", "win64"}  # our FMUs carry no macOS binary, so neither does the container
    line = load_scenario("line")
    linux_only = _without(fmu_paths(fmu_dir, None), tmp_path / "linux", "binaries/win64/")
    out = export_container(line, tmp_path / "Line.fmu", fmu_dir, fmus=linux_only)
    with zipfile.ZipFile(out) as z:
        assert {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")} == {"linux64"}
    with pytest.raises(ContainerError, match="no platform in common"):
        export_container(line, tmp_path / "None.fmu", fmu_dir, fmus=_without(linux_only, tmp_path / "none", "binaries/"))
    assert not (tmp_path / "None.fmu").exists()


def _without(fmus: dict, folder, prefix: str) -> dict:
    """Copies of the FMU files ``fmus`` (role -> path) in ``folder`` without their files under ``prefix``."""
    folder.mkdir()
    copies = {}
    for role, path in fmus.items():
        copies[role] = folder / path.name
        with zipfile.ZipFile(path) as src, zipfile.ZipFile(copies[role], "w") as dst:
            for info in src.infolist():
                if not info.filename.startswith(prefix):
                    dst.writestr(info, src.read(info.filename))
    return copies


def _with_enumeration(vehicle, out):
    """``vehicle`` (FMI 2) with ``current_model`` declared as an Enumeration, as an FMI 2 tool may declare a code: a host
    sets it with fmi2SetInteger, as the Integer it is in our FMI 2 build (bounded by the same items)."""
    with zipfile.ZipFile(vehicle) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                assert b"<TypeDefinitions>" not in data
                data = data.replace(b"</UnitDefinitions>", b'</UnitDefinitions>\n  <TypeDefinitions>\n    <SimpleType name="CurrentModel">'
                                    b'<Enumeration><Item name="none" value="0"/><Item name="constant" value="1"/>'
                                    b'<Item name="gauss_markov" value="2"/></Enumeration></SimpleType>\n  </TypeDefinitions>', 1)
                old = b'<Integer start="0" min="0" max="2" />'
                assert data.count(old) >= 1
                data = data.replace(old, b'<Enumeration declaredType="CurrentModel" start="0" />', 1)
            dst.writestr(info, data)
    return out


@pytest.mark.parametrize("fmi, inside", [(2, 2), (3, 2), (3, 3)])
def test_an_enumeration_inside_keeps_its_type_or_its_bounds(fmi3_dir, tmp_path, fmi, inside):
    """The vehicle's current_model as an Enumeration inside: a container of the same FMI version keeps the Enumeration
    and its type; an FMI 3 container of FMI 2 FMUs declares an Int32 with the enumeration's bounds (an FMI 2
    enumeration is a C int, an FMI 3 one an Int64).  Either way a host that sets it moves the vehicle as our master."""
    fmus = fmu_paths(fmi3_dir, None, inside)
    if inside == 2:
        fmus["vehicle"] = _with_enumeration(fmus["vehicle"], tmp_path / "AuvsyncVehicle.fmu")
    nested = next(v for v in read_model_description(str(fmus["vehicle"])).modelVariables if v.name == "current_model")
    assert nested.type == "Enumeration" and nested.declaredType.name == "CurrentModel"
    items = [(i.name, i.value) for i in nested.declaredType.items]
    assert len(items) == 3 and items[1] == ("constant", "1")
    line = load_scenario("line")
    out = export_container(line, tmp_path / f"Line{fmi}.fmu", fmi3_dir, fmi_version=fmi, fmus=fmus)
    md = read_model_description(str(out))
    v = next(x for x in md.modelVariables if x.name == "auv1.current_model")
    if fmi == inside:
        assert v.type == "Enumeration" and v.declaredType.name == "CurrentModel"
        assert [(i.name, i.value) for i in v.declaredType.items] == items
    else:
        assert (v.type, v.min, v.max, v.declaredType) == ("Int32", "0", "2", None)
        assert "CurrentModel" not in {t.name for t in md.typeDefinitions}
    assert validate_fmu_problems(out) == []
    with_current = auvsync.load_scenario("line").replace({"environment.current.speed": 0.2}).spec
    h = line.experiment.step_size
    res = simulate_fmu(str(out), stop_time=1.0, step_size=h, output_interval=h,
                       start_values={"auv1.current_model": 1, "auv1.current_speed": 0.2})
    ours = run_cosim(with_current, fmi3_dir, "gauss-seidel", 1.0, h)
    names = list(ours.names)
    assert max(float(np.max(np.abs(res[c] - ours.values[:, names.index(c)]))) for c in res.dtype.names[1:]) <= 1e-9


def validate_fmu_problems(path):
    from fmpy.validation import validate_fmu

    from auvsync_orchestrator.fmus.validate import extra_problems

    return list(validate_fmu(str(path))) + extra_problems(path)


def test_generation_date_follows_source_date_epoch(monkeypatch):
    from auvsync_orchestrator.fmus.container_md import generation_date

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1798761600")
    assert generation_date() == "2027-01-01T00:00:00Z"
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    assert generation_date().startswith(str(datetime.now(timezone.utc).year))
