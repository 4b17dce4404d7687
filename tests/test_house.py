"""`make house` (tests/house.py): the repository keeps the shape of issue 17, and the checker finds each kind of breach."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from tests.house import RULES, main, measure

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "tests" / "house.py"


def test_repository_keeps_the_house_rules():
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert done.returncode == 0 and "\nNo breach." in done.stdout, done.stdout.rpartition("\n\n")[2] + done.stderr


# ----------------------------------------------------------------------------- a small house in tmp_path


def doc(what: str) -> str:
    return f'"""{what}.\n\nMay import: lower floors.\n"""\n'


def pyproject(packages: list[str]) -> str:
    listed = ", ".join(f'"{p}"' for p in packages)
    return f'[tool.setuptools]\npackage-dir = {{ "" = "src", "auvsync_orchestrator" = "orchestrator" }}\npackages = [{listed}]\n'


PACKAGES = ["auvsync_core", "auvsync_orchestrator",
            *(f"auvsync_orchestrator.{p}" for p in ("common", "scenario", "results", "results.figures", "cosim", "reference", "campaign"))]


def long_function(name: str, lines: int, decorated: bool = False, indent: str = "") -> str:
    """A def of exactly `lines` lines, its decorator included."""
    head = [f"{indent}@staticmethod"] if decorated else []
    body = [f"{indent}    x{i} = {i}" for i in range(lines - len(head) - 2)]
    return "\n".join([*head, f"{indent}def {name}():", *body, f"{indent}    return 0"]) + "\n"


CLEAN = {
    "orchestrator/__init__.py": doc("The root") + "PROJECT_VERSION = '1'\n",
    "orchestrator/__main__.py": "from .cli import main\n\nmain()\n",
    "orchestrator/common/__init__.py": doc("Common"),
    "orchestrator/common/errors.py": "from .. import PROJECT_VERSION\n\n\nclass RunError(Exception):\n    pass\n",
    "orchestrator/scenario/__init__.py": doc("The scenario") + "from .tables import load\n",
    "orchestrator/scenario/tables.py": "from ..common.errors import RunError\n\n\ndef load(name):\n    from . import network\n    return network\n",
    "orchestrator/scenario/network.py": "X = 1\n",
    "orchestrator/results/__init__.py": doc("The results"),
    "orchestrator/results/store.py": "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from ..scenario import tables\n",
    "orchestrator/results/figures/__init__.py": doc("The figures"),
    "orchestrator/results/figures/fleet.py": "from .. import store\nfrom ...scenario import load\n",
    "orchestrator/cosim/__init__.py": doc("The co-simulation"),
    "orchestrator/cosim/master.py": "from auvsync_orchestrator.results.store import *\nimport auvsync_orchestrator.common.errors\n\n" + long_function("step", 80),
    "orchestrator/reference/__init__.py": doc("The reference engine"),
    "orchestrator/reference/engine.py": "from ..scenario.tables import load\n",
    "orchestrator/run.py": "def run():\n    from .cosim import master\n    from .reference import engine\n    return master, engine\n",
    "orchestrator/cli.py": "from . import campaign\nfrom .results.figures.fleet import store\nfrom .run import run\n\n\ndef main():\n    return run()\n",
    "orchestrator/campaign/__init__.py": doc("Campaigns"),
    "orchestrator/campaign/runner.py": "def go():\n    from ..cli import main\n    return main()\n",
    "orchestrator/scenario/builtin/case1.toml": "[vehicles]\n",
    # not measured: the math kernels (a module and a function over the limits are no breach there)
    "src/auvsync_core/__init__.py": "",
    "src/auvsync_core/big.py": "x = 1\n" * 400 + long_function("kernel", 120),
    "pyproject.toml": pyproject(PACKAGES),
}


def house(tmp_path: Path, changes: dict[str, str] | None = None) -> Path:
    """The clean tree written to tmp_path, with some files replaced or added."""
    for rel, text in {**CLEAN, **(changes or {})}.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


def kinds(report) -> Counter:
    return Counter(b.kind for b in report.breaches)


def test_a_clean_tree_passes_and_every_import_is_seen(tmp_path):
    report = measure(house(tmp_path))
    assert report.breaches == []
    seen = {(i.source, i.target, i.where) for i in report.imports}
    assert {
        ("auvsync_orchestrator.scenario", "auvsync_orchestrator.scenario.tables", "module"),
        ("auvsync_orchestrator.scenario.tables", "auvsync_orchestrator.scenario.network", "function load"),  # from . import x: the submodule
        ("auvsync_orchestrator.results.store", "auvsync_orchestrator.scenario.tables", "TYPE_CHECKING"),
        ("auvsync_orchestrator.results.figures.fleet", "auvsync_orchestrator.results.store", "module"),  # from .. import x
        ("auvsync_orchestrator.results.figures.fleet", "auvsync_orchestrator.scenario", "module"),  # from ...x import a name
        ("auvsync_orchestrator.cosim.master", "auvsync_orchestrator.results.store", "module"),  # star import
        ("auvsync_orchestrator.cosim.master", "auvsync_orchestrator.common.errors", "module"),  # import a.b.c
        ("auvsync_orchestrator.common.errors", "auvsync_orchestrator", "module"),
        ("auvsync_orchestrator.run", "auvsync_orchestrator.cosim.master", "function run"),
        ("auvsync_orchestrator.cli", "auvsync_orchestrator.campaign", "module"),
        ("auvsync_orchestrator.campaign.runner", "auvsync_orchestrator.cli", "function go"),  # campaign <-> cli: allowed
    } <= seen
    assert len(report.imports) == 17
    sizes = {m.name: m.lines for m in report.modules}
    assert "auvsync_core.big" not in sizes and sizes["auvsync_orchestrator.cosim.master"] == 2 + 1 + 80
    assert [f.lines for f in report.functions if f.name == "step"] == [80]
    graph = report.package_graph()
    assert graph[("auvsync_orchestrator.run", "auvsync_orchestrator.cosim")] == 1 and graph[("auvsync_orchestrator.results.figures", "auvsync_orchestrator.results")] == 1
    assert ("auvsync_orchestrator.results", "auvsync_orchestrator.results") not in graph


def test_a_circle_through_a_lazy_import_is_found(tmp_path):
    report = measure(house(tmp_path, {"orchestrator/scenario/network.py": "def f():\n    from .tables import load\n    return load\n"}))
    assert kinds(report) == {"circle": 1}
    [circle] = report.circles
    assert circle["modules"] == ["auvsync_orchestrator.scenario.network", "auvsync_orchestrator.scenario.tables"]
    assert circle["cycle"] in (["auvsync_orchestrator.scenario.network", "auvsync_orchestrator.scenario.tables", "auvsync_orchestrator.scenario.network"],)
    assert {(e["source"], e["where"]) for e in circle["edges"]} == {("auvsync_orchestrator.scenario.network", "function f"),
                                                                   ("auvsync_orchestrator.scenario.tables", "function load")}
    assert "orchestrator/scenario/network.py:2" in report.breaches[0].message


def test_a_circle_of_three_through_a_type_checking_import(tmp_path):
    # store -> tables (TYPE_CHECKING) -> network (lazy) -> store
    report = measure(house(tmp_path, {"orchestrator/scenario/network.py": "from ..results import store\n"}))
    assert kinds(report) == {"circle": 1, "upward": 1}
    assert report.circles[0]["modules"] == ["auvsync_orchestrator.results.store", "auvsync_orchestrator.scenario.network", "auvsync_orchestrator.scenario.tables"]
    assert len(report.circles[0]["cycle"]) == 4


def test_an_upward_import_is_found(tmp_path):
    report = measure(house(tmp_path, {"orchestrator/common/errors.py": "from ..scenario import network\n"}))
    assert kinds(report) == {"upward": 1}
    [breach] = report.breaches
    assert breach.where == "orchestrator/common/errors.py:1"
    assert "auvsync_orchestrator.common.errors (floor 0, auvsync_orchestrator.common) imports auvsync_orchestrator.scenario.network (floor 1" in breach.message


def test_results_may_not_import_its_figures_but_the_figures_may_import_results(tmp_path):
    report = measure(house(tmp_path, {"orchestrator/results/sea.py": "def draw():\n    from .figures import fleet\n    return fleet\n"}))
    assert kinds(report) == {"upward": 1}
    assert "(floor 3, auvsync_orchestrator.results) imports auvsync_orchestrator.results.figures.fleet (floor 5" in report.breaches[0].message


def test_cosim_and_reference_may_not_import_each_other(tmp_path):
    report = measure(house(tmp_path, {"orchestrator/cosim/master.py": "from ..reference import engine\n",
                                      "orchestrator/reference/engine.py": "import auvsync_orchestrator.cosim.master\n"}))
    # and the two imports close a circle
    assert kinds(report) == {"upward": 2, "circle": 1}
    messages = sorted(b.message for b in report.breaches if b.kind == "upward")
    assert "auvsync_orchestrator.cosim.master (floor 4, auvsync_orchestrator.cosim) imports auvsync_orchestrator.reference.engine (floor 4" in messages[0]
    assert "sideways" in messages[0]
    assert "auvsync_orchestrator.reference.engine (floor 4, auvsync_orchestrator.reference) imports auvsync_orchestrator.cosim" in messages[1]


def test_src_may_not_import_the_orchestrator(tmp_path):
    report = measure(house(tmp_path, {"src/auvsync_core/big.py": "from auvsync_orchestrator.scenario import load\n"}))
    assert kinds(report) == {"upward": 1} and "auvsync_core.big (floor -1, auvsync_core)" in report.breaches[0].message


def test_an_81_line_function_is_found_its_decorator_counted(tmp_path):
    cls = "class Master:\n" + long_function("step", 81, decorated=True, indent="    ") + long_function("plain", 80, indent="    ")
    report = measure(house(tmp_path, {"orchestrator/cosim/master.py": cls}))
    assert kinds(report) == {"function-size": 1}
    assert report.breaches[0].message == f"Master.step: 81 lines (limit {RULES['max_function_lines']})"
    assert report.breaches[0].where == "orchestrator/cosim/master.py:2"


def test_a_long_nested_function_is_found(tmp_path):
    outer = "def outer():\n" + long_function("inner", 81, indent="    ") + "    return inner\n"
    report = measure(house(tmp_path, {"orchestrator/cosim/master.py": outer}))
    assert sorted(b.message.split(":")[0] for b in report.breaches) == ["outer", "outer.inner"]
    assert [f.lines for f in report.functions if f.name == "outer"] == [83]


def test_a_451_line_module_is_found_and_450_lines_pass(tmp_path):
    report = measure(house(tmp_path, {"orchestrator/cosim/big.py": "x = 1\n" * 451, "orchestrator/cosim/fits.py": "x = 1\n" * 450}))
    assert kinds(report) == {"module-size": 1}
    assert report.breaches[0].message == "auvsync_orchestrator.cosim.big: 451 lines (limit 450)"


def test_a_package_without_may_import_is_found(tmp_path):
    # said in a comment, not in the docstring that opens the module
    report = measure(house(tmp_path, {"orchestrator/cosim/__init__.py": '"""The co-simulation."""\n# May import: anything\n'}))
    assert kinds(report) == {"docstring": 1} and report.breaches[0].where == "orchestrator/cosim/__init__.py"
    report = measure(house(tmp_path, {"orchestrator/cosim/__init__.py": "import os\n"}))
    assert kinds(report) == {"docstring": 1}


def test_a_package_missing_from_pyproject_is_found(tmp_path):
    report = measure(house(tmp_path, {"orchestrator/cosim/algorithms/__init__.py": doc("The algorithms"),
                                      "orchestrator/cosim/algorithms/jacobi.py": "from ...common import errors\n"}))
    assert kinds(report) == {"pyproject": 1}
    assert "package auvsync_orchestrator.cosim.algorithms (orchestrator/cosim/algorithms) is not in [tool.setuptools] packages" in report.breaches[0].message


def test_a_folder_of_modules_without_init_and_a_stale_pyproject_entry_are_found(tmp_path):
    listed = pyproject([*PACKAGES, "auvsync_orchestrator.gone"])
    report = measure(house(tmp_path, {"orchestrator/cosim/loose/a.py": "x = 1\n", "pyproject.toml": listed}))
    assert kinds(report) == {"package": 1, "pyproject": 1}
    assert "orchestrator/gone/__init__.py does not exist" in [b for b in report.breaches if b.kind == "pyproject"][0].message


@pytest.mark.parametrize("statement, named", [("from .cosim.gone import x", "auvsync_orchestrator.cosim.gone"), ("from ..x import y", "..x"),
                                             ("import auvsync_orchestrator.cosim.gone", "auvsync_orchestrator.cosim.gone")])
def test_an_import_of_a_module_that_is_not_there_is_found(tmp_path, statement, named):
    report = measure(house(tmp_path, {"orchestrator/run.py": f"def run():\n    {statement}\n"}))
    assert kinds(report) == {"unresolved": 1}
    assert report.breaches[0].message == f"auvsync_orchestrator.run imports {named}, which is no module here (function run)"


@pytest.mark.parametrize("broken", [False, True])
def test_the_script_exits_1_on_a_breach_and_prints_json(tmp_path, broken, capsys):
    root = house(tmp_path, {"orchestrator/common/errors.py": "from ..scenario import network\n"} if broken else None)
    done = subprocess.run([sys.executable, str(SCRIPT), "--root", str(root)], capture_output=True, text=True, timeout=60)
    assert done.returncode == (1 if broken else 0), done.stdout + done.stderr
    assert ("1 breach: 1 upward" in done.stdout) == broken and ("No breach." in done.stdout) != broken
    assert main(["--root", str(root), "--json"]) == (1 if broken else 0)
    data = json.loads(capsys.readouterr().out)
    assert data["breach_counts"] == ({"upward": 1} if broken else {})
    scenario_lines = sum(CLEAN[f].count("\n") for f in CLEAN if f.startswith("orchestrator/scenario/") and f.endswith(".py"))
    assert data["packages"]["auvsync_orchestrator.scenario"]["lines"] == scenario_lines
    assert {"from": "auvsync_orchestrator.run", "to": "auvsync_orchestrator.cosim", "imports": 1} in data["package_imports"]
