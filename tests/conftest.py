"""Shared fixtures: the built FMUs (built once per session into a temporary folder)."""

from __future__ import annotations

import os

import pytest

from orchestrator.fmus import build


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build.build_all(out, fleet_sizes=(3, 4))
    return out


@pytest.fixture(scope="session")
def fmi3_dir(fmu_dir):
    """The FMI 2 FMUs of fmu_dir, and the FMI 3 ones (N = 4 and 256) in its fmi3/ subfolder (tests/test_fmi3*.py)."""
    build.build_all(fmu_dir, fleet_sizes=(4, 256), fmi=3)
    return fmu_dir


# AUVSYNC_FAST_TESTS=1 (set by `make mutation`): only the fast unit tests that mutmut runs against every
# mutant: the tests of these files that build no FMU.  (Listed here, not in [tool.mutmut]: a change of
# mutmut's own test selection discards every result it has cached.)
FAST_TEST_FILES = (
    "test_vehicle_model.py", "test_control.py", "test_consensus.py", "test_network.py", "test_paths.py", "test_survey_paths.py",
    "test_sea.py", "test_fast_access.py", "test_campaign.py", "test_oracles_plant.py", "test_oracles_network.py", "test_core_exact.py",
    "test_oracles_sync.py",
)


def pytest_collection_modifyitems(config, items):
    if os.environ.get("AUVSYNC_FAST_TESTS") != "1":
        return
    slow = [item for item in items if "fmu_dir" in getattr(item, "fixturenames", ()) or item.path.name not in FAST_TEST_FILES]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item not in slow]


# The test process loads many pythonfmu FMUs (and ecos, which holds some of them).
# pythonfmu 0.7.0 does not survive the interpreter's own teardown reliably: once
# all 311 tests had passed, the final garbage collection at exit crashed with a
# segmentation fault (exit code 139), and its library destructor uses freed state
# (seen under valgrind).  So the session ends without that teardown: pytest has
# written its report by pytest_unconfigure, and the process leaves there with
# pytest's own exit status.  pytest's temporary folders are left as usual.
_EXIT_STATUS = {}


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS["code"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    # not under mutmut, which runs pytest inside its own process (and loads no FMU: AUVSYNC_FAST_TESTS)
    if "code" in _EXIT_STATUS and not hasattr(config, "workerinput") and "MUTANT_UNDER_TEST" not in os.environ:
        from orchestrator.common.tempdirs import leave

        leave(_EXIT_STATUS["code"])  # with the FMUs the tests extracted
