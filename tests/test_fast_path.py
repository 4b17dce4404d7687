"""The loader shim's fast path (src/fmu_shim, auvsync_fmu_support/shared.py) against pythonfmu's own path.

Each test loads the same built FMU twice in this process: one instance
constructed with ``AUVSYNC_FMU_FAST=1`` (its slave offers itself to the
shim, which then serves fmi2GetReal/fmi2SetReal/fmi2DoStep), one with
``AUVSYNC_FMU_FAST=0`` (every call through pythonfmu's wrapper), drives
both with the same calls and asserts equal answers, values bit for bit.
The shim's debug output proves which path each instance took.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

ROOT = Path(__file__).resolve().parent.parent


class Loaded:
    """One instance of a built FMU, with the messages its logger received."""

    def __init__(self, path: Path, name: str, fast: bool, monkeypatch):
        monkeypatch.setenv("AUVSYNC_FMU_FAST", "1" if fast else "0")
        monkeypatch.setenv("AUVSYNC_SHIM_DEBUG", "1")
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []

        def log(env, instance_name, status, category, message):
            self.messages.append(message.decode("utf-8", "replace") if message else "")

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)

    def start(self, parameters=None):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if parameters:
            self.set(parameters)
        self.fmu.exitInitializationMode()

    def get(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, values: dict):
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def outputs(self):
        return [v.name for v in self.md.modelVariables if v.causality == "output" and v.type == "Real"]


def _pair(path, name, monkeypatch, capfd, parameters=None):
    fast = Loaded(path, name + "_fast", True, monkeypatch)
    slow = Loaded(path, name + "_slow", False, monkeypatch)
    err = capfd.readouterr().err
    assert f"instance {name}_fast: fast path on" in err
    assert f"instance {name}_slow: fast path on" not in err and "AUVSYNC_FMU_FAST=0: fast path off" in err
    for x in (fast, slow):
        x.start(parameters)
    return fast, slow


def _same(a, b):
    assert len(a) == len(b)
    assert all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b)), (a, b)


@pytest.mark.golden
def test_closed_loop_through_the_shim_equals_pythonfmus_path(fmu_dir, monkeypatch, capfd):
    """A vehicle and its controller stepped by hand: every get after every kind of call is equal."""
    veh_f, veh_s = _pair(fmu_dir / "AuvsyncVehicle.fmu", "veh", monkeypatch, capfd, {"u0": 1.2, "psi0": 0.3})
    ctl_f, ctl_s = _pair(fmu_dir / "AuvsyncController.fmu", "ctl", monkeypatch, capfd, {"k1": 0.7, "lambda0": 0.4})
    state_in = ("x", "y", "psi", "u", "v", "r")
    light = ("xi", "xi_dot", "path_ratio", "path_ratio_dot")
    commands = ("F", "Gamma", "F_dot", "Gamma_dot")
    rng = np.random.default_rng(5)
    saved = None
    t, h = 0.0, 0.01
    for k in range(300):
        for veh, ctl in ((veh_f, ctl_f), (veh_s, ctl_s)):
            ctl.set(dict(zip(state_in, veh.get(state_in))))
        _same(ctl_f.get(light), ctl_s.get(light))  # the light outputs alone: guidance only
        u_d = 1.0 + 0.3 * math.sin(0.05 * k) + (0.01 * rng.standard_normal() if k % 7 == 0 else 0.0)
        for ctl in (ctl_f, ctl_s):
            ctl.set({"u_d": u_d, "u_d_dot": 0.015 * math.cos(0.05 * k)})
        cmd_f, cmd_s = ctl_f.get(commands), ctl_s.get(commands)
        _same(cmd_f, cmd_s)
        veh_f.set(dict(zip(commands, cmd_f)))
        veh_s.set(dict(zip(commands, cmd_s)))
        for a, b, one in ((veh_f, veh_s, "F"), (ctl_f, ctl_s, "u_d")):
            _same(a.get(a.outputs()), b.get(b.outputs()))  # every output, as a master records them
            _same(a.get([one]), b.get([one]))  # an input read back
        if k == 100:
            saved = [x.fmu.getFMUstate() for x in (veh_f, veh_s, ctl_f, ctl_s)]
            t_saved = t
        if k == 200:
            for x, s in zip((veh_f, veh_s, ctl_f, ctl_s), saved):
                x.fmu.setFMUstate(s)
            t = t_saved
        for x in (veh_f, veh_s, ctl_f, ctl_s):
            x.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    final = veh_f.get(("x", "y", "psi"))
    _same(final, veh_s.get(("x", "y", "psi")))
    assert abs(final[0]) + abs(final[1]) > 1.0  # the vehicle did move


def test_an_exception_in_a_fast_step_is_reported_as_before(fmu_dir, monkeypatch, capfd):
    fast, slow = _pair(fmu_dir / "AuvsyncVehicle.fmu", "bad", monkeypatch, capfd)
    statuses = []
    for x in (fast, slow):
        x.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
        x.set({"F": 1e300})
        with pytest.raises(FMICallException) as err:
            x.fmu.doStep(currentCommunicationPoint=0.01, communicationStepSize=0.01)
        statuses.append(err.value.status)
    assert statuses[0] == statuses[1] > 1
    assert any("integrating the state" in m and "F = 1e+300" in m for m in fast.messages), fast.messages
    assert [m.replace("bad_fast", "bad") for m in fast.messages] == [m.replace("bad_slow", "bad") for m in slow.messages]


def test_a_warning_while_a_fast_get_evaluates_reaches_the_host(fmu_dir, monkeypatch, capfd):
    """The controller at rest logs a warning as it evaluates F: the shim hands it to pythonfmu to deliver."""
    fast, slow = _pair(fmu_dir / "AuvsyncController.fmu", "rest", monkeypatch, capfd)
    for x in (fast, slow):
        x.set({"u": 0.0, "v": 0.0})
        assert x.get(("F", "Gamma")) == [0.0, 0.0]
    warn = [m.replace("rest_fast", "rest") for m in fast.messages if "total speed is zero" in m]
    assert len(warn) == 1 and warn == [m.replace("rest_slow", "rest") for m in slow.messages if "total speed is zero" in m]


def test_reset_offers_the_new_slave_and_repeats_the_run(fmu_dir, monkeypatch, capfd):
    fast = Loaded(fmu_dir / "AuvsyncVehicle.fmu", "again", True, monkeypatch)
    runs = []
    for _ in range(2):
        fast.start({"u0": 1.1})
        fast.set({"F": 12.0, "Gamma": 0.4})
        for k in range(50):
            fast.fmu.doStep(currentCommunicationPoint=0.01 * k, communicationStepSize=0.01)
        runs.append(fast.get(fast.outputs()))
        fast.fmu.reset()
    assert runs[0] == runs[1]
    assert capfd.readouterr().err.count("instance again: fast path on") == 3  # instantiate, then each reset


@pytest.mark.golden
def test_whole_network_run_is_bit_identical_without_the_fast_path(fmu_dir, tmp_path):
    """case1_acoustic (TDMA, losses, the sync FMU) for 20 s in two processes: fast path on and off."""
    script = (
        "import json, os, sys\n"
        "from pathlib import Path\n"
        "import numpy as np\n"
        "from auvsync_orchestrator.run import run_cosim\n"
        "from auvsync_orchestrator.scenario import load_scenario\n"
        "res = run_cosim(load_scenario('case1_acoustic'), Path(sys.argv[2]), 'gauss-seidel', 20.0, 0.01)\n"
        "np.save(sys.argv[3], res.values)\n"
        "print(json.dumps(res.names), flush=True)\n"
        "from auvsync_orchestrator.common.tempdirs import leave\n"
        "leave(0)\n"
    )
    out = {}
    for fast in ("1", "0"):
        env = dict(os.environ, AUVSYNC_FMU_FAST=fast, AUVSYNC_SHIM_DEBUG="1")
        npy = tmp_path / f"fast{fast}.npy"
        done = subprocess.run([sys.executable, "-c", script, str(ROOT), str(fmu_dir), str(npy)], env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        on = done.stderr.count(": fast path on")
        assert on == (9 if fast == "1" else 0), on
        out[fast] = (json.loads(done.stdout.strip().splitlines()[-1]), np.load(npy))
    assert out["1"][0] == out["0"][0]
    assert out["1"][1].shape == out["0"][1].shape == (2001, len(out["0"][0]))
    assert np.array_equal(out["1"][1], out["0"][1])
    rx = [j for j, n in enumerate(out["1"][0]) if n.startswith("sync.rx_")]
    assert out["1"][1][-1, rx].sum() > 0  # packets were received: the network did run
