"""Shared fixtures: the built FMUs (built once per session into a temporary folder), a headless browser.

Under pytest-xdist (``make test``: ``-n 2``) the FMUs are still built once per session: the first
worker to need them builds them, under a file lock, into a folder all workers of the session share
(the parent of each worker's own temporary folder); the others wait for it and take what it built.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest

from auvsync_orchestrator.fmus import build

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")


def _session_root(tmp_path_factory) -> Path:
    """The temporary folder of the whole session: this process's own, or, in a worker of pytest-xdist, the one its workers share."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextmanager
def _built_once(folder: Path, name: str):
    """Yields True to the one process of the session that is to build ``name`` into ``folder``, False to the others once it has.

    A build that fails leaves no mark: the next process to ask builds again (and fails with its own error).
    """
    folder.mkdir(parents=True, exist_ok=True)
    done = folder / f".{name}.built"
    with open(folder / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if done.exists():
            yield False
            return
        yield True
        done.touch()


@pytest.fixture(scope="session", autouse=True)
def user_config(tmp_path_factory):
    """The session's XDG_CONFIG_HOME (shared by its workers): the builds record their Python there
    (auvsync_orchestrator.fmus.user_python), and the C hosts the tests start read it, not the user's own file.
    Every build of the session writes the same content; a test that needs another uses an XDG_CONFIG_HOME of its own."""
    folder = _session_root(tmp_path_factory) / "config"
    folder.mkdir(parents=True, exist_ok=True)
    saved = os.environ.get("XDG_CONFIG_HOME")
    os.environ["XDG_CONFIG_HOME"] = str(folder)
    yield folder
    if saved is None:
        os.environ.pop("XDG_CONFIG_HOME", None)
    else:
        os.environ["XDG_CONFIG_HOME"] = saved


@pytest.fixture(autouse=True)
def no_campaign_worker_left():
    """Each test ends with no long-lived campaign worker of its own still alive: a test that ran
    ``execute_run`` in this process leaves its thread's worker (auvsync_orchestrator.campaign.supervisor) for the
    next run, which would be another test's, and a test counting its run's worker would find two."""
    yield
    supervisor = sys.modules.get("auvsync_orchestrator.campaign.supervisor")
    if supervisor is not None:
        supervisor.stop_all()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory, user_config):
    out = _session_root(tmp_path_factory) / "fmus"
    with _built_once(out, "fmi2") as first:
        if first:
            build.build_all(out, fleet_sizes=(3, 4))
    return out


@pytest.fixture(scope="session")
def fmi3_dir(fmu_dir):
    """The FMI 2 FMUs of fmu_dir, and the FMI 3 ones (N = 4 and 256) in its fmi3/ subfolder (tests/test_fmi3*.py)."""
    with _built_once(fmu_dir, "fmi3") as first:
        if first:
            build.build_all(fmu_dir, fleet_sizes=(4, 256), fmi=3)
    return fmu_dir


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """The documentation site, built once per session as ``make docs`` builds it (strict), into a temporary folder."""
    out = _session_root(tmp_path_factory) / "site"
    with _built_once(out.parent, "site") as first:
        if first:
            done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)], cwd=ROOT,
                                  capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"}, timeout=600)
            assert done.returncode == 0, done.stderr[-4000:]
    return out


@pytest.fixture(scope="module")
def browser():
    """Debian's headless Chromium driven by Selenium through Debian's chromium-driver, both named explicitly.

    ``make system-deps`` installs them (as root); Selenium Manager, which would download a driver or
    a browser, is made to fail if anything calls it.
    """
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        # make system-deps installs them as root (and so CI's `make test`); a user's machine without root may lack them
        if os.geteuid() == 0:
            pytest.fail("Debian's chromium and chromium-driver are not installed: run make system-deps (as root)")
        pytest.skip("Debian's chromium and chromium-driver are not installed (make system-deps, as root)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common import selenium_manager

    def no_download(*args, **kwargs):
        raise AssertionError("Selenium Manager was called: it would download a driver or a browser")

    saved = selenium_manager.SeleniumManager.binary_paths
    selenium_manager.SeleniumManager.binary_paths = no_download
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1200,1000"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    try:
        yield driver
    finally:
        driver.quit()
        selenium_manager.SeleniumManager.binary_paths = saved


# AUVSYNC_FAST_TESTS=1 (set by `make mutation`): only the fast unit tests that mutmut runs against every
# mutant: the tests of these files that build no FMU.  (Listed here, not in [tool.mutmut]: a change of
# mutmut's own test selection discards every result it has cached.)
FAST_TEST_FILES = (
    "test_vehicle_model.py", "test_control.py", "test_consensus.py", "test_network.py", "test_paths.py", "test_survey_paths.py",
    "test_sea.py", "test_fast_access.py", "test_campaign.py", "test_oracles_plant.py", "test_oracles_network.py", "test_core_exact.py",
    "test_oracles_sync.py",
)


# Tests that cannot share the machine with other tests: each starts a cluster of processes (a Dask
# scheduler and workers) and some hold a run to a timeout of seconds, which a second worker of the
# suite beside them would make fail for no fault of the code.  Marked serial here: `make test` runs
# them alone, after the parallel part (pytest -m serial).
SERIAL_TEST_FILES = ("test_campaign_runs.py", "test_campaign_seeds.py", "test_campaign_security.py")


@pytest.hookimpl(tryfirst=True)  # before -m selects by the marks
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SERIAL_TEST_FILES:
            item.add_marker(pytest.mark.serial)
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
        from auvsync_orchestrator.common.tempdirs import leave

        leave(_EXIT_STATUS["code"])  # with the FMUs the tests extracted
