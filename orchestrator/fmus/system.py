"""The wired system of a scenario: which FMU instances, with which parameters, connected how.

:func:`system` turns a scenario into data a master runs (and an SSP/OSP file
describes): :class:`Instance` (an FMU file and its parameter values),
:class:`Connection` (``source_instance.output -> target_instance.input``),
fixed input values and time signals.  :func:`fmu_paths` finds (and builds
when missing or stale) the FMU files a scenario needs.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from auvsync_controller_fmu.path_parameters import parameters_from_path
from auvsync_core.network import ESTIMATORS, LOSS_MODELS, MACS, NetworkConfig
from auvsync_sync_fmu.slave import link_capacity

from ..scenario import formation_offsets, is_networked
from . import build, sea
from .cfmu import package as cpackage
from .impl import parse_impl

STATE = ("x", "y", "psi", "u", "v", "r")



COMMANDS = ("F", "Gamma", "F_dot", "Gamma_dot")



def _fmu_specs(n_vehicles: int | None, fmi: int = 2) -> dict:
    specs = build.specs(fmi)
    if n_vehicles is not None:
        specs["sync"] = build.sync_spec(n_vehicles, fmi)
    return specs



def stale_fmus(fmu_dir: Path, n_vehicles: int | None = None, fmi: int = 2, impl="python") -> list:
    """The specs of the FMUs a run needs that are missing in ``fmu_dir`` or were built from other sources.

    ``fmi`` 3: the FMI 3 FMUs, in ``fmu_dir/fmi3`` (:attr:`~.build.FmuSpec.file_name`).  ``impl``: which
    implementation of each (:func:`.impl.parse_impl`); the C FMUs are those of ``fmu_dir/c``, and a C FMU's
    spec is returned as ``(spec, "c")``.
    """
    fmu_dir = Path(fmu_dir)
    choice = parse_impl(impl)
    out = []
    for role, spec in _fmu_specs(n_vehicles, fmi).items():
        item = (spec, "c") if choice[role] == "c" else spec
        if not fmu_is_current(fmu_dir, item):
            out.append(item)
    return out


@contextmanager
def _build_lock(fmu_dir: Path):
    """Hold ``fmu_dir``'s build lock (POSIX ``flock``): processes that share one FMU folder build each FMU once."""
    try:
        import fcntl
    except ImportError:  # Windows: no lock; each FMU is still written atomically, at worst twice
        yield
        return
    fmu_dir.mkdir(parents=True, exist_ok=True)
    with open(fmu_dir / ".auvsync-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        yield


#: FMU files found current while :func:`sources_checked_once` is in force: (item, path, inode, size, modification time)
_FOUND_CURRENT: set = set()
#: whether :func:`_current` trusts :data:`_FOUND_CURRENT` (inside :func:`sources_checked_once`)
_ONCE = [False]


@contextmanager
def sources_checked_once():
    """Within it, an FMU file found current is not compared with the FMU sources again until the file changes.

    An FMU is current when its file records the sources it was built from
    (:func:`.build.is_current`, :func:`.cfmu.package.is_current`): a check that
    stats every source file (about 265).  A campaign's worker, which runs many
    runs of the FMUs its campaign checked and hashed when it started, checks
    each FMU file once, and again only when the file's inode, size or
    modification time changed (a rebuild); a source edited during the
    campaign is thus not noticed by it (its runs go on with the FMUs the
    campaign started with, whose sha256 is checked before each run).
    """
    before, _ONCE[0] = _ONCE[0], True
    try:
        yield
    finally:
        _ONCE[0] = before


def fmu_is_current(fmu_dir: Path, item, once: bool = False) -> bool:
    """Whether the FMU of ``item`` (a spec, or ``(spec, "c")``) in ``fmu_dir`` is built from the current sources.

    ``once`` (or :func:`sources_checked_once` in force): an FMU file found current before, unchanged since, is current.
    """
    path = Path(fmu_dir) / (cpackage.file_name(item[0]) if isinstance(item, tuple) else item.file_name)
    key = None
    if once or _ONCE[0]:
        try:
            st = path.stat()
        except OSError:
            return False
        key = (item, str(path), st.st_ino, st.st_size, st.st_mtime_ns)
        if key in _FOUND_CURRENT:
            return True
    current = cpackage.is_current(item[0], path) if isinstance(item, tuple) else build.is_current(item, path)
    if current and key is not None:
        _FOUND_CURRENT.add(key)
    return current


def build_stale(fmu_dir: Path, stale) -> list:
    """Build what :func:`stale_fmus` returned; the paths written.

    Under the folder's build lock, each still stale once the lock is held (another process, a campaign's
    worker or a second ``auvsync run``, may have built it meanwhile).
    """
    fmu_dir = Path(fmu_dir)
    out = []
    for item in stale:
        with _build_lock(fmu_dir):
            if fmu_is_current(fmu_dir, item):
                continue
            if isinstance(item, tuple):
                out.append(cpackage.build_c_fmu(item[0], fmu_dir)[0])
            else:
                out.append(build.build_fmu(item, fmu_dir))
    return out



def fmu_paths(fmu_dir: Path, n_vehicles: int | None = None, fmi: int = 2, impl="python") -> dict:
    """Paths of the built FMUs in ``fmu_dir`` (and the sync FMU for a fleet); ``fmi`` 3: those in ``fmu_dir/fmi3``.

    An FMU that is missing, or was built from other sources than the current
    ones, is built first (:func:`stale_fmus` tells which, for a caller that
    says so beforehand).  ``impl``: python or c per role (:func:`.impl.parse_impl`).
    """
    fmu_dir = Path(fmu_dir)
    build_stale(fmu_dir, stale_fmus(fmu_dir, n_vehicles, fmi, impl))
    choice = parse_impl(impl)
    return {key: fmu_dir / (cpackage.file_name(spec) if choice[key] == "c" else spec.file_name)
            for key, spec in _fmu_specs(n_vehicles, fmi).items()}



def controller_parameters(scenario, spec) -> dict:
    values = sea.controller_parameters(scenario, spec)
    values.update({k: getattr(scenario.gains, k) for k in ("k0", "k1", "k2", "k3", "k4")})
    values.update(parameters_from_path(spec.path))
    values["lambda0"] = spec.lambda0
    values["s0"] = 0.0
    values["xi0"] = spec.xi0
    values["speed_mode"] = 1 if scenario.speed_reference == "total" else 0
    return values



def sync_parameters(scenario) -> dict:
    """The sync FMU's parameters: bands, normalisation lengths, the edge list and the network."""
    n = len(scenario.vehicles)
    values = {}
    for i, (spec, band) in enumerate(zip(scenario.vehicles, scenario.sync.bands), start=1):
        values.update({f"rho_{i}": spec.rho, f"u_min_{i}": band.u_min, f"u_max_{i}": band.u_max})
    values.update(fmu_parameters(scenario.network, n, link_capacity(n)))
    return values



def vehicle_parameters(scenario, spec) -> dict:
    values = sea.vehicle_parameters(scenario, spec)
    values.update(x0=spec.x0, y0=spec.y0, psi0=spec.psi0, u0=spec.u0, v0=spec.v0, r0=spec.r0)
    return values



SYNC = "sync"



def system(scenario, fmus: dict):
    """Instances, connections, fixed inputs and time signals of the wired system.

    Per vehicle: a controller ``<name>_ctrl`` and a vehicle ``<name>``.  A
    fleet adds one sync instance ``sync``: controller i's xi, xi_dot,
    path_ratio, path_ratio_dot feed its inputs xi_i, ...; its u_d_i and
    u_d_dot_i feed controller i; the formation offsets are signals of time.
    Without a sync block each controller gets its constant u_d.
    """
    instances, connections, fixed, signals = [], [], {}, []
    for i, spec in enumerate(scenario.vehicles, start=1):
        veh, ctrl = spec.name, f"{spec.name}_ctrl"
        instances.append(Instance(ctrl, fmus["controller"], controller_parameters(scenario, spec)))
        instances.append(Instance(veh, fmus["vehicle"], vehicle_parameters(scenario, spec)))
        connections += [Connection(f"{veh}.{name}", f"{ctrl}.{name}") for name in STATE]
        connections += [Connection(f"{ctrl}.{name}", f"{veh}.{name}") for name in COMMANDS]
        connections += [Connection(f"{veh}.{a}", f"{ctrl}.{b}") for a, b in sea.CONNECTIONS]
        fixed.update({f"{veh}.{name}": value for name, value in sea.FIXED_VEHICLE_INPUTS.items()})
        if scenario.fleet:
            connections += [
                Connection(f"{ctrl}.xi", f"{SYNC}.xi_{i}"),
                Connection(f"{ctrl}.xi_dot", f"{SYNC}.xi_dot_{i}"),
                Connection(f"{ctrl}.path_ratio", f"{SYNC}.ratio_{i}"),
                Connection(f"{ctrl}.path_ratio_dot", f"{SYNC}.ratio_dot_{i}"),
                Connection(f"{veh}.x", f"{SYNC}.x_{i}"),
                Connection(f"{veh}.y", f"{SYNC}.y_{i}"),
                Connection(f"{SYNC}.u_d_{i}", f"{ctrl}.u_d"),
                Connection(f"{SYNC}.u_d_dot_{i}", f"{ctrl}.u_d_dot"),
            ]
        else:
            fixed[f"{ctrl}.u_d"] = spec.u_d
            fixed[f"{ctrl}.u_d_dot"] = 0.0
    if scenario.fleet:
        n = len(scenario.vehicles)
        instances.append(Instance(SYNC, fmus["sync"], sync_parameters(scenario)))
        refs = [f"{SYNC}.offset_{i}" for i in range(1, n + 1)] + [f"{SYNC}.offset_dot_{i}" for i in range(1, n + 1)]
        signals.append((refs, formation_offsets(scenario)))
    return instances, connections, fixed, signals



def with_event_log(instances, scenario, event_log) -> list:
    """The instances of :func:`system`, the sync FMU of a networked fleet told to write its packet events to ``event_log``."""
    if event_log is None or not is_networked(scenario):
        return list(instances)
    return [Instance(i.name, i.fmu, {**i.parameters, "event_log": str(event_log)}) if i.name == SYNC else i for i in instances]


def fmu_parameters(config: NetworkConfig, n: int, capacity: int) -> dict:
    """The sync FMU's parameter values for this network (see :mod:`auvsync_sync_fmu.slave`)."""
    if len(config.links) > capacity:
        raise ValueError(f"network: {len(config.links)} links (with their windows) exceed the sync FMU's edge list of {capacity} entries")
    values = {
        "mac": MACS.index(config.mac),
        "period": config.period,
        "slot": config.slot,
        "guard": config.guard,
        "payload_bytes": config.payload_bytes,
        "bit_rate": config.bit_rate,
        "bits": config.bits,
        "xi_range": config.xi_range,
        "xi_dot_range": config.xi_dot_range,
        "sound_speed": config.sound_speed,
        "extra_delay": config.extra_delay,
        "loss_model": LOSS_MODELS.index(config.loss.model),
        "loss_p": config.loss.p,
        "loss_p_gb": config.loss.p_gb,
        "loss_p_bg": config.loss.p_bg,
        "loss_good": config.loss.loss_good,
        "loss_bad": config.loss.loss_bad,
        "loss_range_max": config.loss.range_max,
        "loss_p_at_range_max": config.loss.p_at_range_max,
        "seed": config.seed,
        "estimator": ESTIMATORS.index(config.estimator),
        "trigger": 0 if config.trigger is None else 1,
        "topology_period": config.topology_period,
    }
    if config.trigger is not None:
        values.update(trigger_c0=config.trigger.c0, trigger_c1=config.trigger.c1, trigger_alpha=config.trigger.alpha)
    for i in range(1, n + 1):
        values[f"phase_{i}"] = config.phases[i - 1] if config.phases is not None else -1.0
    for k in range(1, capacity + 1):
        if k <= len(config.links):
            lk = config.links[k - 1]
            values.update({f"link_{k}_i": lk.i + 1, f"link_{k}_j": lk.j + 1, f"link_{k}_w": lk.w,
                           f"link_{k}_t_on": lk.t_on, f"link_{k}_t_off": lk.t_off})
        else:
            values.update({f"link_{k}_i": 0, f"link_{k}_j": 0})
    return values


@dataclass(frozen=True)
class Instance:
    """One FMU instance of the system."""

    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)



@dataclass(frozen=True)
class Connection:
    """``source`` output feeds ``target`` input, both as ``instance.variable``."""

    source: str
    target: str
