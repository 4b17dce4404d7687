"""Shared fixtures: the built FMUs (built once per session into a temporary folder)."""

from __future__ import annotations

import pytest

from orchestrator import build


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build.build_all(out, fleet_sizes=(3, 4))
    return out
