"""Shared fixtures: the built FMUs (built once per session into a temporary folder)."""

from __future__ import annotations

import pytest

from orchestrator import build


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build.build_all(out, fleet_sizes=(3, 4))
    return out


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

    if "code" in _EXIT_STATUS and not hasattr(config, "workerinput"):
        from orchestrator.tempdirs import leave

        leave(_EXIT_STATUS["code"])  # with the FMUs the tests extracted
