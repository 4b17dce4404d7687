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


class _MutatedAlias:
    """Under ``make mutation``: ``auvsync_sync_fmu`` is the module mutmut mutated, ``sync_fmu`` of its ``mutants/src``.

    mutmut names a mutant after its file (``src/sync_fmu/slave.py`` is ``sync_fmu.slave``) and recognises
    it by the module name of the function called; the package's import name (package-dir) is another.
    So the import name is made an alias of the folder's name, which mutmut put first on ``sys.path``."""

    NAMES = {"auvsync_sync_fmu": "sync_fmu"}

    def find_spec(self, fullname, path=None, target=None):
        import importlib.util

        head, _, rest = fullname.partition(".")
        if head not in self.NAMES:
            return None
        real = ".".join(p for p in (self.NAMES[head], rest) if p)
        module = importlib.import_module(real)
        return importlib.util.spec_from_loader(fullname, self, origin=getattr(module, "__file__", None), is_package=hasattr(module, "__path__"))

    def create_module(self, spec):
        import importlib

        head, _, rest = spec.name.partition(".")
        return importlib.import_module(".".join(p for p in (self.NAMES[head], rest) if p))

    def exec_module(self, module):
        pass  # (the real module ran when it was imported)


if "MUTANT_UNDER_TEST" in os.environ:
    sys.meta_path.insert(0, _MutatedAlias())

from auvsync_orchestrator.fmus import build  # noqa: E402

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
    Every build of the session writes the same content; a test that needs another uses an XDG_CONFIG_HOME of its own.

    Likewise the session's AUVSYNC_CACHE (auvsync_orchestrator.common.filecache): the compiled files that the builds
    of every worker share (the C FMUs' objects, the shim, the C loop), empty when the session starts, so that a
    session costs what a fresh machine's does."""
    root = _session_root(tmp_path_factory)
    folder, cache = root / "config", root / "cache"
    folder.mkdir(parents=True, exist_ok=True)
    saved = {name: os.environ.get(name) for name in ("XDG_CONFIG_HOME", "AUVSYNC_CACHE")}
    os.environ["XDG_CONFIG_HOME"], os.environ["AUVSYNC_CACHE"] = str(folder), str(cache)
    yield folder
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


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


# The long profile: tests `make test` leaves to `make test-long` (CI runs both; the whole suite is
# both).  A test is here when it takes more than about five seconds on a quiet machine and `make test`
# keeps a shorter test of the same thing (named in the reason).  Each pattern is a regular expression
# matched at the start of the test's id under tests/; every one must match a test.
LONG_TESTS = {
    # test_fleet: make test keeps the paper's cases on the C FMUs and 30 s of case1 against the reference
    r"test_fleet\.py::test_case(1_reaches_the_papers_final_state|2_formation_phases)\[cosim\]": "750 s on the Python FMUs (make test: their C twins)",
    r"test_fleet\.py::test_case1_reaches_the_papers_final_state\[reference\]": "the reference engine over case1's 450 s",
    r"test_fleet\.py::test_case2_formation_phases\[reference\]": "the reference engine over case2's 300 s",
    r"test_fleet\.py::test_case1_cosimulation_matches_the_fleet_reference$": "450 s of both engines (make test: the first 30 s)",
    r"test_fleet\.py::test_VS_does_not_increase": "the reference engine over case1's 450 s",
    r"test_fleet\.py::test_plots_are_written": "the figures of 750 s of runs (make test: test_plots)",
    # the C FMUs: make test keeps x86-64 Linux without Python, arm64 under qemu, the C cores' sanitizer tests,
    # and the C FMUs against the Python ones on the networked and sea scenarios
    r"test_c_platforms\.py::test_x86_64_windows_under_wine": "a wine prefix and six runs under wine",
    r"test_c_platforms\.py::test_sanitized_build_runs_clean": "builds under ASan/UBSan (make test: the C cores' sanitizer tests)",
    r"test_c_controller_fmu\.py::test_c_controller_under_address_and_undefined_behaviour_sanitizers": "a sanitizer build",
    r"test_c_sync_fmu\.py::test_c_sync_fmu_equals_the_python_one_step_by_step\[(?!2-2\])": "the other networks of the grid (make test: 2-2)",
    r"test_c_sync_fmu\.py::test_a_c_sync_fmu_for_32_vehicles": "32 vehicles on a lossy network (make test: the step-by-step grid)",
    r"test_c_sync_fmu\.py::test_a_c_sync_fmu_beyond_16_vehicles_initialises_and_steps\[3-256\]": "256 vehicles (make test: 17)",
    r"test_c_vehicle_fmu\.py::test_c_vehicle_equals_python_vehicle_step_by_step\[still-2\]": "(make test: the other sea states)",
    r"test_c_frame\.py::test_validator_passes": "fmpy's validator on every C FMU (make test: test_c_hosts validates them)",
    r"test_c_frame\.py::test_the_token_follows_the_sources": "rebuilds of every C FMU",
    r"test_c_random\.py": "random fleets on both implementations, at length in make test-long (make test: test_c_equality's scenarios)",
    r"test_c_equality\.py::test_the_c_fmus_run_every_scenario_as_the_python_fmus\[(case1|case2|survey_lawnmower)\]": "(make test: the networked and sea variants)",
    r"test_c_equality\.py::test_each_c_model_among_python_fmus\[(vehicle|controller)\]": "(make test: the sync model)",
    r"test_c_equality\.py::test_the_c_fmus_in_several_processes": "(make test: test_parallel on the Python FMUs)",
    r"test_c_equality\.py::test_a_campaign_of_c_fmus": "(make test: a run of the C FMUs in a long-lived campaign worker)",
    # other hosts: make test keeps ecos on case1 and fmpy setting the survey's string parameters
    r"test_hosts\.py::test_fmpy_ssp_runs_case1": "case1 as an SSP in fmpy",
    r"test_hosts\.py::test_libcosim_runs_case1": "case1 in libcosim",
    r"test_hosts\.py::test_fmpy_ssp_drives_case2s": "case2 as an SSP in fmpy",
    r"test_hosts\.py::test_the_network_lives_in_the_fmu_ecos_and_libcosim_run_it_as_we_do": "(make test: ecos runs case1)",
    r"test_survey_fmus\.py::test_ecos_and_libcosim_set_the_string_parameters": "(make test: fmpy sets them)",
    r"test_container\.py::test_acoustic_container_exchanges_the_same_packets": "the acoustic fleet as one FMU (make test: the plain container)",
    # studies: make test keeps the shorter runs of each feature
    r"test_sea\.py::test_gauss_markov_run_same_seed_identical_and_within_bounds": "(make test: the Gauss-Markov model's unit tests)",
    r"test_sea\.py::test_case1_with_one_vehicle_30_percent_heavier_converges": "case1 to convergence",
    r"test_sea\.py::test_still_water_and_no_limits_are_identical_to_before\[(case1|case1_acoustic|case1_triggered|case2|survey_lissajous)\]":
        "the fleets (make test: the single vehicles and three survey paths)",
    r"test_sea\.py::test_cross_current_with_compensation\[circle": "(make test: the line)",
    r"test_scenarios\.py::test_cosimulation_converges_to_the_reference\[(circle|polynomial)\]": "(make test: every built-in converges)",
    r"test_scenarios\.py::test_builtin_scenario_converges\[reference-(circle|polynomial)\]": "(make test: the line, and every cosim)",
    r"test_network\.py::test_(prediction_removes|periodic_broadcasts_with_prediction|event_triggered_broadcasting|summary_and_event_log_agree"
    r"|case1_acoustic_converges|switching_topology)": "studies of 450 s (make test: the co-simulation against the reference over TDMA)",
    r"test_survey\.py::test_(lissajous_pair|spline_through_10_points|waypoint_path_with_90_degree_turns)":
        "(make test: the lawnmower and the closest approach)",
    r"test_animate\.py::test_(networked_run_in_two_processes|case2_gif|reference_engine_and_a_single_vehicle|mp4_goes_through_ffmpeg|a_failing_ffmpeg)":
        "runs to animate (make test: the frames' unit tests)",
    r"test_plots\.py::test_run_plot_draws_every_packet_of_the_event_log": "(make test: the other figures)",
    r"test_results\.py::test_summary_is_computed_at_full_rate_whatever_the_interval": "runs at several intervals (make test: the summary's other tests)",
    r"test_fast_access\.py::test_staged_transfers_give_the_same_run_with_fewer_calls": "(make test: the table-driven calls' unit tests)",
    r"test_fast_path\.py::test_whole_network_run_is_bit_identical_without_the_fast_path": "(make test: the fast path's other tests)",
    r"test_declarations\.py::test_every_bound_is_accepted_and_a_value_past_it_refused_with_error\[(sync-2|.*-3)\]":
        "(make test: the vehicle's and the controller's, FMI 2)",
    r"test_fmi3\.py::test_fmi3_runs_equal_the_fmi2_runs\[(survey_lawnmower|case1_acoustic)": "(make test: case1)",
    r"test_fmi3\.py::test_fmi3_systems_step_in_the_c_loop_as_in_the_python_loop\[(case1_acoustic|case1-jacobi)": "(make test: case2)",
    # runs that end early or in several processes: make test keeps one of each
    r"test_run_folders\.py::test_an_interrupted_run_writes_a_full_summary\[15-": "(make test: the interrupt at 2 %)",
    r"test_run_folders\.py::test_fmu_step_time_is_measured_in_every_process_of_a_jobs_run": "(make test: one process)",
    r"test_run_folders\.py::test_the_folder_stands_alone_with_its_scenario": "a run, then its folder run again",
    r"test_run_folders\.py::test_a_failed_run_writes_a_full_summary\[(fmu-error|failed-step)\]": "(make test: the watchdog's)",
    r"test_report_folders\.py::test_a_long_packet_log_is_thinned": "a long networked run",
    r"test_faults\.py::test_signal_stops_a_real_run_and_keeps_the_results\[2-130-": "SIGINT (make test: SIGTERM in the co-simulation)",
    r"test_faults\.py::test_native_hang_ends_the_process_after_writing_the_results\[py-": "(make test: the C FMUs in the C loop)",
    r"test_parallel\.py::test_(case2_in_processes_equals_the_serial_master|a_ring_with_uneven_shares|"
    r"jobs_on_a_networked_fleet_equals_the_serial_run_with_its_event_log\[range\])": "(make test: the networked fleet with bernoulli losses in processes)",
    r"test_api\.py::test_networked_run_with_two_jobs_equals_one_job": "(make test: test_parallel's)",
    # campaigns and studies
    r"test_campaign_workers\.py::test_(batches_are_whole|a_worker_killed_mid_campaign|a_run_that_ends_its_worker"
    r"|a_run_in_a_long_lived_worker_is_auvsync_run_byte_for_byte\[python\])": "(make test: a run of the C FMUs in a long-lived worker)",
    r"test_campaign_studies\.py::test_(saltelli_indices|tune_finds_the_known_optimum|morris_effects|a_trial_whose_run_is_lost)":
        "studies through the pipeline (make test: Ishigami's indices)",
    r"test_api\.py::test_campaign_through_the_api_matches_single_runs": "(make test: the grid on a local cluster)",
    r"test_notebook\.py": "five co-simulations of 150 s",
    r"test_wheel\.py": "an sdist, a wheel and a new venv (make test: house.py checks pyproject.toml's packages)",
    r"test_fuzz_limits\.py::test_report_of_mutated_folders_stays_within_the_limit": "(make test: mutated sizes)",
    # the campaigns on clusters of their own (serial): make test keeps the grid, the TLS campaign and the quick checks
    r"test_campaign_runs\.py::(?!test_grid_on_a_local_cluster)": "(make test: the grid on a local cluster)",
    r"test_campaign_seeds\.py::test_a_(null_metric|networked_campaign|gauss_markov)": "(make test: the other seeds' tests)",
    r"test_campaign_security\.py::test_(a_tune|a_dashboard|a_local_campaign_listens|no_dashboard_prints)": "(make test: a campaign on a TLS scheduler)",
}


def _long_pattern():
    import re

    return {key: re.compile(key) for key in LONG_TESTS}


@pytest.hookimpl(tryfirst=True)  # before -m selects by the marks
def pytest_collection_modifyitems(config, items):
    patterns, matched = _long_pattern(), set()
    for item in items:
        if item.path.name in SERIAL_TEST_FILES:
            item.add_marker(pytest.mark.serial)
        test_id = item.nodeid.removeprefix("tests/")
        for key, pattern in patterns.items():
            if pattern.match(test_id):
                item.add_marker(pytest.mark.long)
                matched.add(key)
    if {Path(a).name for a in config.args} <= {"tests", ""} and len(items) > 1000:  # the whole suite collected
        stale = sorted(set(LONG_TESTS) - matched)
        if stale:
            raise pytest.UsageError(f"tests/conftest.py LONG_TESTS: no test matches {stale}")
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
