"""A broken FMU gives an error that names the FMU and the Python exception."""

import subprocess
import sys

import pytest

from auvsync_orchestrator.common.errors import CoSimulationError
from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.fmus.system import Instance

SLAVES = {
    "raises": ("ValueError('deliberately broken at instantiation')", '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BrokenRaises(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        if kwargs["instance_name"] != "dummyInstance":  # the builder instantiates it too
            raise ValueError("deliberately broken at instantiation")

    def do_step(self, t, h):
        return True
'''),
    "import": ("No module named 'auvsync_no_such_module'", '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BrokenImport(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        if kwargs["instance_name"] != "dummyInstance":
            import auvsync_no_such_module  # noqa: F401

    def do_step(self, t, h):
        return True
'''),
}


@pytest.mark.parametrize("case", list(SLAVES))
def test_broken_fmu_error_names_fmu_and_exception(case, tmp_path):
    expected, source = SLAVES[case]
    script = tmp_path / f"auvsync_test_broken_{case}.py"
    script.write_text(source)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_path)], check=True, cwd=tmp_path, capture_output=True)
    fmu = next(tmp_path.glob("Broken*.fmu"))
    with pytest.raises(CoSimulationError) as err:
        CoSimulation([Instance("thing", fmu)], []).run(1.0, 0.1)
    message = str(err.value)
    assert "'thing'" in message and fmu.stem in message
    assert expected in message
    assert "Failed to instantiate model" not in message
