"""The C twin of the consensus, formation and network cores, compiled for ctypes (tests/test_c_sync_core.py).

:func:`build` compiles ``src/auvsync_c/core/{consensus,formation,network}.c`` and the test probe
``tests/c_core/sync_probe.c`` into one shared library with the C twin's flags; :func:`c_config` turns a
:class:`~auvsync_core.network.NetworkConfig` into the C ``NetworkConfig``; :class:`CNetwork` drives the C
network as :class:`~auvsync_core.network.Network` is driven.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

from auvsync_core.network import ESTIMATORS, LOSS_MODELS, MACS

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "src" / "auvsync_c" / "core"
SOURCES = [CORE / f"{m}.c" for m in ("consensus", "formation", "network")] + [ROOT / "tests" / "c_core" / "sync_probe.c"]
#: the C twin's flags (no -ffast-math, no contraction of a * b + c into one rounding)
FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-fPIC", "-shared"]
#: the largest fleet of the library built for the tests
MAX_N = 8
D, I, I64 = ctypes.c_double, ctypes.c_int, ctypes.c_int64


def build(out: Path, extra=()) -> ctypes.CDLL:
    """The core as a shared library in ``out`` (``extra``: more compiler flags, e.g. sanitizers)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = out / "libauvsync_sync_core.so"
    cmd = [cc, *FLAGS, *extra, f"-DNETWORK_MAX_N={MAX_N}", f"-I{CORE}", "-o", str(lib), *map(str, SOURCES), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"cc failed: {' '.join(cmd)}\n{done.stderr}")
    return declare(ctypes.CDLL(str(lib)))


class CLoss(ctypes.Structure):
    _fields_ = [("model", I)] + [(k, D) for k in ("p", "p_gb", "p_bg", "loss_good", "loss_bad", "range_max", "p_at_range_max")]


class CLink(ctypes.Structure):
    _fields_ = [("i", I), ("j", I), ("w", D), ("t_on", D), ("t_off", D)]


class CConfig(ctypes.Structure):
    _fields_ = [
        ("mac", I), ("period", D), ("has_phases", I), ("phases", D * MAX_N), ("slot", D), ("guard", D),
        ("payload_bytes", I64), ("bit_rate", D), ("bits", I64), ("xi_range", D), ("xi_dot_range", D),
        ("sound_speed", D), ("extra_delay", D), ("loss", CLoss), ("seed", I64), ("estimator", I),
        ("has_trigger", I), ("c0", D), ("c1", D), ("alpha", D), ("n_links", I), ("links", CLink * (4 * MAX_N)),
        ("topology_period", D),
    ]


class CEdge(ctypes.Structure):
    _fields_ = [("i", I), ("j", I), ("w", D)]


class CBand(ctypes.Structure):
    _fields_ = [("u_min", D), ("u_max", D)]


class CSchedule(ctypes.Structure):
    _fields_ = [("n_phases", I), ("n", I), ("t_start", ctypes.POINTER(D)), ("transition", ctypes.POINTER(D)),
                ("offsets", ctypes.POINTER(D))]


def declare(lib):
    P, S = ctypes.c_void_p, ctypes.c_size_t
    pd = ctypes.POINTER(D)
    sig = {
        "probe_repr": (None, [D, ctypes.c_char_p]),
        "probe_hypot": (D, [D, D]),
        "quantise": (D, [D, D, I64]),
        "link_seed": (ctypes.c_uint64, [ctypes.c_uint64, I, I]),
        "components": (I, [I, P, S, P, P]),
        "components_text": (I, [I, P, ctypes.c_char_p, S]),
        "check_bands": (I, [P, I, D, ctypes.c_char_p, S]),
        "speed_command": (None, [I] + [pd] * 7 + [P, P, P, pd, pd, pd, pd, pd]),
        "speed_from_coupling": (None, [I] + [pd] * 5 + [P, pd, pd]),
        "linear_gain": (D, [P, I]),
        "lyapunov_VS": (D, [pd, P, S]),
        "check_schedule": (I, [P, ctypes.c_char_p, S]),
        "offsets_at": (None, [D, P, pd, pd]),
        "network_check": (I, [P, I, ctypes.c_char_p, S]),
        "network_init": (I, [P, P, I, pd, D, ctypes.c_char_p, S]),
        "network_next_event": (D, [P, D]),
        "network_deliver": (I, [P, D, ctypes.c_char_p, S]),
        "network_transmit": (I, [P, D, pd, pd, pd, pd, ctypes.c_char_p, S]),
        "network_coupling": (None, [P, D, pd, pd, pd, pd, pd, pd]),
        "network_age": (None, [P, D, pd]),
        "probe_network_size": (S, []),
        "probe_config_size": (S, []),
        "probe_n_flight": (I, [P]),
        "probe_counters": (None, [P, ctypes.POINTER(ctypes.c_longlong)]),
        "probe_drain": (I, [P, ctypes.c_char_p, S]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    return lib


def doubles(values):
    values = list(values)
    return (D * max(1, len(values)))(*values)


def c_config(cfg) -> CConfig:
    c = CConfig()
    c.mac = MACS.index(cfg.mac)
    c.period, c.slot, c.guard = cfg.period, cfg.slot, cfg.guard
    c.has_phases = cfg.phases is not None
    for k, ph in enumerate(cfg.phases or ()):
        c.phases[k] = ph
    c.payload_bytes, c.bit_rate, c.bits = cfg.payload_bytes, cfg.bit_rate, cfg.bits
    c.xi_range, c.xi_dot_range, c.sound_speed, c.extra_delay = cfg.xi_range, cfg.xi_dot_range, cfg.sound_speed, cfg.extra_delay
    lo = cfg.loss
    c.loss = CLoss(LOSS_MODELS.index(lo.model), lo.p, lo.p_gb, lo.p_bg, lo.loss_good, lo.loss_bad, lo.range_max, lo.p_at_range_max)
    c.seed, c.estimator = cfg.seed, ESTIMATORS.index(cfg.estimator)
    c.has_trigger = cfg.trigger is not None
    if cfg.trigger is not None:
        c.c0, c.c1, c.alpha = cfg.trigger.c0, cfg.trigger.c1, cfg.trigger.alpha
    c.n_links = len(cfg.links)
    for k, lk in enumerate(cfg.links):
        c.links[k] = CLink(lk.i, lk.j, lk.w, lk.t_on, lk.t_off)
    c.topology_period = cfg.topology_period
    return c


class CNetwork:
    """The C network, driven like :class:`auvsync_core.network.Network` (values as Python lists)."""

    def __init__(self, lib, cfg, n, rho, t0=0.0):
        self.lib, self.n = lib, n
        self.buf = ctypes.create_string_buffer(lib.probe_network_size())
        self.msg = ctypes.create_string_buffer(512)
        if lib.network_init(self.buf, ctypes.byref(c_config(cfg)), n, doubles(rho), t0, self.msg, 512):
            raise ValueError(self.msg.value.decode())

    def _ok(self, rc):
        if rc:
            raise RuntimeError(self.msg.value.decode())

    def deliver(self, t):
        self._ok(self.lib.network_deliver(self.buf, t, self.msg, 512))

    def transmit(self, t, xi, xi_dot, x, y):
        self._ok(self.lib.network_transmit(self.buf, t, doubles(xi), doubles(xi_dot), doubles(x), doubles(y), self.msg, 512))

    def next_event(self, t):
        return self.lib.network_next_event(self.buf, t)

    def coupling(self, t, xi, xi_dot, offsets, offsets_dot):
        Le, Le_dot = (D * self.n)(), (D * self.n)()
        self.lib.network_coupling(self.buf, t, doubles(xi), doubles(xi_dot), doubles(offsets), doubles(offsets_dot), Le, Le_dot)
        return list(Le), list(Le_dot)

    def age(self, t):
        out = (D * self.n)()
        self.lib.network_age(self.buf, t, out)
        return list(out)

    def counters(self):
        """(tx, rx, lost, next_tx) per vehicle."""
        out = (ctypes.c_longlong * (4 * self.n))()
        self.lib.probe_counters(self.buf, out)
        n = self.n
        return [list(out[k * n:(k + 1) * n]) for k in range(4)]

    def n_flight(self):
        return self.lib.probe_n_flight(self.buf)

    def drain_lines(self):
        out = ctypes.create_string_buffer(1 << 20)
        count = self.lib.probe_drain(self.buf, out, len(out))
        assert count >= 0
        return out.value.decode().splitlines(keepends=True)
