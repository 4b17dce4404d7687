"""The master against systems with exact answers (issue 20).

Four tiny pythonfmu FMUs, built once for this module: a ramp (y = 1 + t), a constant (y = 3), a gain
(y = 2 u, direct feedthrough) and an integrator (x' = u, integrated exactly for an input held over the
step).  Each writes the FMI calls it receives to a trace file.  With a step of 0.25 s every value below is
exact in binary, so the master's results are compared for equality.

Chain ramp -> g1 -> g2 -> i2 (y = 2u twice) and const -> i1:
* Gauss-Seidel: inputs resolved in dependency order at each t_k, so g2.y(t_k) = 4 (1 + t_k) and i2
  integrates 4 (1 + t_k) over [t_k, t_k+1];
* Jacobi: every output read before any input is set, so each connection carries one step:
  g2.y(t_k) = 4 (1 + t_(k-1)) and i2 integrates 4 (1 + t_(k-2)) (indices clamped at 0: the start is
  resolved in dependency order by both masters);
* i1.x(t_k) = 3 t_k under both.
The connections are listed against the dependency order, so a master that applied them as listed fails.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.fmus.system import Connection, Instance

#: module names unique to this test (FMUs share sys.modules in one Python host: FMI-NOTES)
SLAVES = {
    "AuvsyncOracleRamp": """
        class AuvsyncOracleRamp(Fmi2Slave):
            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.t = 0.0
                self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, getter=self._y))

            def _y(self):
                trace(self, "get y")
                return 1.0 + self.t

            def setup_experiment(self, start_time, stop_time=None, tolerance=None):
                self.t = start_time

            def do_step(self, current_time, step_size):
                trace(self, f"step {current_time!r}")
                self.t = current_time + step_size
                return True
    """,
    "AuvsyncOracleConst": """
        class AuvsyncOracleConst(Fmi2Slave):
            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, getter=self._y))

            def _y(self):
                trace(self, "get y")
                return 3.0

            def do_step(self, current_time, step_size):
                trace(self, f"step {current_time!r}")
                return True
    """,
    "AuvsyncOracleGain": """
        class AuvsyncOracleGain(Fmi2Slave):
            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.u = 0.0
                self.register_variable(Real("u", causality=Fmi2Causality.input, getter=lambda: self.u, setter=self._set_u))
                self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, getter=self._y))

            def _set_u(self, value):
                trace(self, f"set u {value!r}")
                self.u = value

            def _y(self):
                trace(self, "get y")
                return 2.0 * self.u

            def do_step(self, current_time, step_size):
                trace(self, f"step {current_time!r}")
                return True
    """,
    "AuvsyncOracleIntegrator": """
        class AuvsyncOracleIntegrator(Fmi2Slave):
            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.u = 0.0
                self.x = 0.0
                self.register_variable(Real("u", causality=Fmi2Causality.input, getter=lambda: self.u, setter=self._set_u))
                self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, getter=self._x))

            def _set_u(self, value):
                trace(self, f"set u {value!r}")
                self.u = value

            def _x(self):
                trace(self, "get x")
                return self.x

            def do_step(self, current_time, step_size):
                trace(self, f"step {current_time!r}")
                self.x += self.u * step_size  # exact for the input held over the step
                return True
    """,
}

HEADER = """
import os

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real


def trace(slave, what):
    path = os.environ.get("AUVSYNC_ORACLE_TRACE")
    if path:
        with open(path, "a") as f:
            f.write(f"{slave.instance_name} {what}\\n")
"""

H = 0.25
N_STEPS = 8


@pytest.fixture(scope="module")
def oracle_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("oracle_fmus")
    paths = {}
    for name, body in SLAVES.items():
        script = out / f"{name.lower()}_slave.py"
        script.write_text(HEADER + "\n\n" + textwrap.dedent(body))
        done = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(out)],
                              capture_output=True, text=True, cwd=out)
        assert done.returncode == 0, done.stderr
        paths[name] = out / f"{name}.fmu"
        assert paths[name].exists()
    return paths


def system(fmus):
    instances = [Instance("ramp", fmus["AuvsyncOracleRamp"]), Instance("const", fmus["AuvsyncOracleConst"]),
                 Instance("g1", fmus["AuvsyncOracleGain"]), Instance("g2", fmus["AuvsyncOracleGain"]),
                 Instance("i1", fmus["AuvsyncOracleIntegrator"]), Instance("i2", fmus["AuvsyncOracleIntegrator"])]
    # listed against the dependency order: i2 <- g2 <- g1 <- ramp
    connections = [Connection("g2.y", "i2.u"), Connection("g1.y", "g2.u"), Connection("ramp.y", "g1.u"), Connection("const.y", "i1.u")]
    return CoSimulation(instances, connections)


def run(fmus, master, tmp_path, monkeypatch):
    trace = tmp_path / f"trace_{master}.txt"
    monkeypatch.setenv("AUVSYNC_ORACLE_TRACE", str(trace))
    res = system(fmus).run(N_STEPS * H, H, master=master)
    monkeypatch.delenv("AUVSYNC_ORACLE_TRACE")
    return res, trace.read_text().splitlines()


def t_(k):
    return H * max(k, 0)


def test_gauss_seidel_chain_and_integrators_are_exact(oracle_fmus, tmp_path, monkeypatch):
    res, _ = run(oracle_fmus, "gauss-seidel", tmp_path, monkeypatch)
    assert list(res.time) == [t_(k) for k in range(N_STEPS + 1)]
    assert list(res.column("g1.y")) == [2.0 * (1.0 + t_(k)) for k in range(N_STEPS + 1)]
    assert list(res.column("g2.y")) == [4.0 * (1.0 + t_(k)) for k in range(N_STEPS + 1)]  # no delay through the chain
    assert list(res.column("i1.x")) == [3.0 * t_(k) for k in range(N_STEPS + 1)]
    i2 = [sum(H * 4.0 * (1.0 + t_(m)) for m in range(k)) for k in range(N_STEPS + 1)]
    assert list(res.column("i2.x")) == i2
    assert i2[-1] == 4.0 * (2.0 + 0.5 * 2.0 * 2.0 - 0.5 * H * 2.0)  # 4 (T + T^2/2 - h T/2): the left Riemann sum of 4(1+t)


def test_jacobi_delays_every_connection_by_one_step(oracle_fmus, tmp_path, monkeypatch):
    res, _ = run(oracle_fmus, "jacobi", tmp_path, monkeypatch)
    assert list(res.column("g1.y")) == [2.0 * (1.0 + t_(k)) for k in range(N_STEPS + 1)]
    assert list(res.column("g2.y")) == [4.0 * (1.0 + t_(k - 1)) for k in range(N_STEPS + 1)]
    assert list(res.column("i1.x")) == [3.0 * t_(k) for k in range(N_STEPS + 1)]
    assert list(res.column("i2.x")) == [sum(H * 4.0 * (1.0 + t_(m - 2)) for m in range(k)) for k in range(N_STEPS + 1)]


def _steps(trace):
    """The trace cut into communication steps: each part starts at the first doStep of a step."""
    parts, current = [], []
    for line in trace:
        if line.split()[1] == "step" and current and current[-1].split()[1] != "step":
            parts.append(current)
            current = []
        current.append(line)
    parts.append(current)
    return parts


@pytest.mark.parametrize("master", ["gauss-seidel", "jacobi"])
def test_calls_within_a_step_follow_the_master_algorithm(master, oracle_fmus, tmp_path, monkeypatch):
    _, trace = run(oracle_fmus, master, tmp_path, monkeypatch)
    parts = _steps(trace)
    # the first part: initialisation (inputs in dependency order) and the exchange and record at t_0
    assert len(parts) == N_STEPS + 1
    for k, part in enumerate(parts[1:]):
        t = H * k
        steps = [f"{name} step {t!r}" for name in ("ramp", "const", "g1", "g2", "i1", "i2")]
        assert part[:6] == steps, f"step {k}: every FMU steps first, in instance order"
        t1 = H * (k + 1)
        g1_u, g2_u, i2_u = 1.0 + t1, 2.0 * (1.0 + t_(k + 1 if master == "gauss-seidel" else k)), \
            4.0 * (1.0 + t_(k + 1 if master == "gauss-seidel" else k - 1))
        if master == "gauss-seidel":
            exchange = ["ramp get y", f"g1 set u {g1_u!r}", "g1 get y", f"g2 set u {g2_u!r}", "g2 get y", f"i2 set u {i2_u!r}",
                        "const get y", "i1 set u 3.0"]
        else:
            exchange = ["g2 get y", "g1 get y", "ramp get y", "const get y",
                        f"i2 set u {i2_u!r}", f"g2 set u {g2_u!r}", f"g1 set u {g1_u!r}", "i1 set u 3.0"]
        got = part[6:6 + len(exchange)]
        if master == "gauss-seidel":
            # dependency order: each read after the writes it depends on; independent chains in either order
            chain = [c for c in got if c.split()[0] in ("ramp", "g1", "g2", "i2")]
            assert chain == exchange[:6], f"step {k}"
            assert sorted(got) == sorted(exchange), f"step {k}"
        else:
            reads, writes = got[:4], got[4:]
            assert all(" get " in c for c in reads) and all(" set " in c for c in writes), f"step {k}: every read before any write"
            assert sorted(reads) == sorted(exchange[:4]) and sorted(writes) == sorted(exchange[4:]), f"step {k}"
        # then the recorded outputs, each FMU once, after the exchange
        assert sorted(part[6 + len(exchange):]) == sorted(["ramp get y", "const get y", "g1 get y", "g2 get y", "i1 get x", "i2 get x"])
