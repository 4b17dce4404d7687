"""What the model descriptions declare, read from the built FMUs and held against what the FMUs do.

* every unit is the one of its variable's quantity (the table ``QUANTITIES`` of
  the declarations), defined with the declared base-unit exponents; every
  enumeration has its type with the items of the declaration;
* every ``min``/``max`` is what the FMU accepts: the bound itself is accepted,
  a value past it is refused with fmi2Error / fmi3Error (not Fatal) and a
  message that names the variable, the value and the bound;
* a bad value in one instance leaves another instance of the same FMU in
  the same process stepping, with the results of an instance alone;
* the GUID / instantiation token is the one of the sources and declarations,
  and an instantiation with another is refused with a message naming both.
"""

from __future__ import annotations

import math
import uuid
import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from auvsync_fmu_support.declare import POSITIVE, QUANTITIES, UNITS
from auvsync_orchestrator.fmus import build, fmi3
from auvsync_orchestrator.fmus.system import fmu_paths

N = 4
FMI2_ERROR = 3


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    """(fmi version, key) -> path of the built FMU (FMI 3 ones built into fmu_dir/fmi3 if missing)."""
    return {(fmi, key): path for fmi in (2, 3) for key, path in fmu_paths(fmu_dir, N, fmi).items()}


def _declarations(key):
    spec = {"vehicle": build.VEHICLE, "controller": build.CONTROLLER}.get(key) or build.sync_spec(N)
    return {v.name: v for v in build._declarations(spec)[0]}, spec


def _root(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# --- units, quantities, enumerations --------------------------------------------------------------

@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("key", ("vehicle", "controller", "sync"))
def test_every_unit_is_its_quantitys_and_defined_with_its_exponents(fmus, fmi, key):
    root = _root(fmus[(fmi, key)])
    declared, _ = _declarations(key)
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    types = {t.get("name"): t for t in (root.find("TypeDefinitions") or ())}
    if fmi == 2:
        nodes = [(sv.get("name"), sv[0]) for sv in root.find("ModelVariables")]
    else:
        nodes = [(v.get("name"), v) for v in root.find("ModelVariables") if v.get("causality") != "independent"]
    by_array = {}
    for var in declared.values():
        by_array.setdefault(var.array[0] if (fmi == 3 and var.array) else var.name, var)
    checked = 0
    for name, node in nodes:
        var = by_array[name]
        kind = node.tag
        if kind in ("Real", "Float64"):
            quantity, unit = node.get("quantity"), node.get("unit")
            assert quantity == var.the_quantity and QUANTITIES[quantity] == unit == var.unit, name
            base = units[unit].find("BaseUnit")
            exponents = {k: int(v) for k, v in base.attrib.items()} if base is not None else None
            assert exponents == UNITS[unit], (name, unit)
            checked += 1
        elif kind == "Enumeration":
            items = types[node.get("declaredType")]
            items = items.find("Enumeration") if fmi == 2 else items
            got = [(int(i.get("value")), i.get("name")) for i in items.findall("Item")]
            assert got == [(value, item) for value, item, _ in var.items], name
            assert (int(node.get("min")), int(node.get("max"))) == (got[0][0], got[-1][0]), name
        elif var.items:  # FMI 2: the Integer code, bounded by its items, its items named in its description
            assert kind == "Integer" and fmi == 2, name
            assert (int(node.get("min")), int(node.get("max"))) == (var.items[0][0], var.items[-1][0]), name
            assert all(str(value) in var.description for value, _, _ in var.items), name
        elif kind in ("Integer", "Int32", "Int64"):
            assert node.get("quantity") == var.the_quantity and var.the_quantity in QUANTITIES, name
            assert node.get("min") is not None, f"{name}: a count or a code without a lower bound"
    assert checked > 10
    assert "m/s1.5" not in units or units["m/s1.5"].find("BaseUnit") is None  # s^-1.5: FMI exponents are integers


@pytest.mark.parametrize("fmi", (2, 3))
def test_counters_are_discrete_integers_and_codes_enumerations(fmus, fmi):
    md = read_model_description(str(fmus[(fmi, "sync")]))
    var = {v.name: v for v in md.modelVariables}
    for name in (("tx_1", "rx_2", "lost_4") if fmi == 2 else ("tx", "rx", "lost")):
        assert (var[name].type, var[name].variability) == ("Integer" if fmi == 2 else "Int64", "discrete"), name
    for name in ("mac", "loss_model", "estimator", "trigger"):
        if fmi == 3:
            assert var[name].type == "Enumeration" and var[name].declaredType is not None, name
        else:  # an Integer bounded by its items (libcosim and ecos cannot set FMI 2 Enumerations)
            assert var[name].type == "Integer" and (var[name].min, var[name].max) != (None, None), name
    for name in ("loss_p", "loss_p_gb", "loss_bad", "loss_p_at_range_max"):
        assert (float(var[name].min), float(var[name].max)) == (0.0, 1.0), name


@pytest.mark.parametrize("key", ("vehicle", "controller", "sync"))
def test_one_statement_of_the_frames_in_every_description(fmus, key):
    from auvsync_core.vehicle_model import FRAMES

    for fmi in (2, 3):
        text = _root(fmus[(fmi, key)]).get("description")
        assert text.endswith(FRAMES) and "north" not in text, (fmi, key)
    if key != "sync":
        assert "F_dot and Gamma_dot" in text and "canInterpolateInputs is false" in text


# --- bounds: what the FMU accepts -----------------------------------------------------------------

#: parameters that move with a bounded one, so that the set is valid but for the bound tried
#: (eq. (20) needs a common midpoint of the speed bands; an edge joins two vehicles or none)
COMPANIONS = {
    "u_min_1": lambda v: {"u_max_1": 2.0 - v},
    "link_1_i": lambda v: {"link_1_j": 0} if v == 0 else {"link_1_j": 1 if v != 1 else 2},
    "link_1_j": lambda v: {"link_1_i": 0} if v == 0 else {"link_1_i": 1 if v != 1 else 2},
    "trigger": lambda v: {"trigger_c0": 0.1, "mac": 1},  # (an event trigger needs a threshold c0 + c1 > 0 and broadcasts)
}


def _past(var, bound, side):
    """A value just past ``bound`` (side -1: below the min, +1: above the max)."""
    if var.kind == "Integer":
        return bound + side
    if bound == POSITIVE and side < 0:
        return 0.0
    return math.nextafter(bound, side * math.inf)


def _bounded(declared):
    """(variable, value, accepted) to try: each bound of the first element of each family, and just past it."""
    seen, out = set(), []
    for var in declared.values():
        if var.causality != "parameter" or var.kind == "String":
            continue
        family = var.array[0] if var.array else var.name
        if family in seen:
            continue
        seen.add(family)
        for bound, side in ((var.min, -1), (var.max, +1)):
            if bound is not None:
                out += [(var, bound, True), (var, _past(var, bound, side), False)]
    return out


class Instance:
    """One instance of a built FMU (FMI 2 or 3) through fmpy, its log messages kept."""

    def __init__(self, path, fmi, name):
        self.md = read_model_description(str(path))
        self.fmi = fmi
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        cls = FMU2Slave if fmi == 2 else FMU3Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=_unzipped(path), modelIdentifier=self.md.coSimulation.modelIdentifier,
                       instanceName=name)
        self.messages = []
        if fmi == 2:
            self.fmu.instantiate(loggingOn=True, callbacks=None)
        else:
            self.fmu.instantiate(loggingOn=True)

    def set(self, name, value, element=1):
        vr, kind = self.vr[name], self.type[name]
        f = self.fmu
        if kind in ("Real", "Float64"):
            (f.setReal if self.fmi == 2 else f.setFloat64)([vr], [float(value)])
        elif kind == "Enumeration" and self.fmi == 3:
            f.setInt64([vr], [int(value)])
        else:
            (f.setInteger if self.fmi == 2 else f.setInt32)([vr], [int(value)])

    def status(self, call) -> int:
        try:
            call()
        except FMICallException as err:
            return err.status
        return 0

    def initialise(self) -> int:
        f = self.fmu
        if self.fmi == 2:
            f.setupExperiment(startTime=0.0)
            return self.status(f.enterInitializationMode) or self.status(f.exitInitializationMode)
        return self.status(lambda: f.enterInitializationMode(startTime=0.0)) or self.status(f.exitInitializationMode)

    def free(self):
        self.fmu.freeInstance()


_UNZIPPED = {}


def _unzipped(path):
    if str(path) not in _UNZIPPED:
        _UNZIPPED[str(path)] = extract(str(path))
    return _UNZIPPED[str(path)]


def _fmi3_name(var):
    """The FMI 3 variable a declaration is (an array's elements are one variable: the first element is tried)."""
    return var.array[0] if var.array else var.name


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("key", ("vehicle", "controller", "sync"))
def test_every_bound_is_accepted_and_a_value_past_it_refused_with_error(fmus, fmi, key, capfd):
    declared, _ = _declarations(key)
    tried = _bounded(declared)
    assert len(tried) >= 8
    wrong = []
    for var, value, accepted in tried:
        x = Instance(fmus[(fmi, key)], fmi, "bounds")
        settings = {var.name: value, **COMPANIONS.get(var.name, lambda v: {})(value)}
        for name, v in settings.items():
            target = _fmi3_name(declared[name]) if fmi == 3 else name
            if fmi == 3 and declared[name].array:  # the whole array, the first element at the value
                n = len([d for d in declared.values() if d.array and d.array[0] == target])
                values = [d.start for d in declared.values() if d.array and d.array[0] == target]
                values[0] = v
                f = x.fmu
                ((f.setFloat64 if declared[name].kind == "Real" else f.setInt32)([x.vr[target]], values))
                assert len(values) == n
            else:
                x.set(target, v)
        status = x.initialise()
        x.free()
        said = capfd.readouterr()
        if accepted and status > 1:
            wrong.append(f"{var.name} = {value!r}: refused ({status}): {said.out.strip()[-200:]}")
        if not accepted:
            if status != FMI2_ERROR:
                wrong.append(f"{var.name} = {value!r}: returned {status}, not Error")
            elif var.name not in said.out or "bound" not in said.out and "none of its values" not in said.out:
                wrong.append(f"{var.name} = {value!r}: the message does not name the variable and its bound: {said.out!r}")
    assert not wrong, "\n".join(wrong)


# --- errors: one bad instance, another going on ---------------------------------------------------

def _steps(x, fmi, n=20):
    f = x.fmu
    set_real = f.setReal if fmi == 2 else f.setFloat64
    get_real = f.getReal if fmi == 2 else f.getFloat64
    set_real([x.vr["F"], x.vr["Gamma"]], [12.0, 0.5])
    for k in range(n):
        f.doStep(k * 0.05, 0.05)
    return get_real([x.vr["x"], x.vr["y"], x.vr["psi"]])


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_bad_value_fails_its_own_instance_with_error_and_another_steps_on(fmus, fmi, capfd):
    path = fmus[(fmi, "vehicle")]
    alone = Instance(path, fmi, "alone")
    assert alone.initialise() == 0
    expected = _steps(alone, fmi)
    alone.free()

    good, bad = Instance(path, fmi, "good"), Instance(path, fmi, "bad")
    bad.set("max_substep", 0.0)
    assert good.initialise() == 0
    assert bad.initialise() == FMI2_ERROR
    said = capfd.readouterr().out
    assert "bad: max_substep = 0.0 is below its bound: max_substep must be > 0" in said
    assert _steps(good, fmi) == expected  # the same process, the same FMU: the good instance is untouched

    # an input that makes the model fail: Error from doStep, naming it; the good instance still steps
    worse = Instance(path, fmi, "worse")
    assert worse.initialise() == 0
    (worse.fmu.setReal if fmi == 2 else worse.fmu.setFloat64)([worse.vr["F"]], [math.inf])
    assert worse.status(lambda: worse.fmu.doStep(0.0, 0.05)) == FMI2_ERROR
    said = capfd.readouterr().out
    assert "worse: integrating the state" in said and "F = inf" in said
    good.fmu.doStep(1.0, 0.05)
    for x in (good, bad, worse):
        x.free()


# --- identity ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("key", ("vehicle", "sync"))
def test_identity_is_that_of_the_sources_and_declarations_and_checked(fmus, fmi, key, capfd):
    path = fmus[(fmi, key)]
    md = read_model_description(str(path))
    declared, spec = _declarations(key)
    from dataclasses import replace

    tag = build._bundle_tag(replace(spec, fmi=fmi))
    assert md.guid == fmi3.instantiation_token(tag, tuple(declared.values()))
    assert uuid.UUID(md.guid.strip("{}")).version == 5  # a name-based UUID: no clock, no MAC address
    other = "{" + str(uuid.uuid4()) + "}"
    cls = FMU2Slave if fmi == 2 else FMU3Slave
    f = cls(guid=other, unzipDirectory=_unzipped(path), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="wrong")
    with pytest.raises(Exception, match="nstantiate"):
        f.instantiate(loggingOn=True)
    said = capfd.readouterr().out
    assert other in said and md.guid in said


@pytest.mark.parametrize("key", ("vehicle", "controller", "sync"))
def test_fmi3_fmus_carry_no_sources_that_would_build_another_binary(fmus, key):
    path = fmus[(3, key)]
    ident = _root(path).find("CoSimulation").get("modelIdentifier")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert not [n for n in names if n.startswith("sources/")]
    assert f"binaries/x86_64-linux/{ident}.so" in names and f"binaries/x86_64-linux/{ident}_pythonfmu.so" in names
