"""The test profiles: what `make test` leaves to `make test-long`, and the serial files the Makefile names."""

import re
from pathlib import Path

from tests import conftest

ROOT = Path(__file__).resolve().parents[1]


def test_the_makefile_runs_the_serial_files_conftest_marks():
    makefile = (ROOT / "Makefile").read_text()
    listed = re.search(r"^SERIAL_TESTS := (.*)$", makefile, re.MULTILINE).group(1).split()
    assert sorted(Path(p).name for p in listed) == sorted(conftest.SERIAL_TEST_FILES)
    assert all((ROOT / p).is_file() for p in listed)


def test_every_long_test_says_why_and_ci_runs_both_profiles():
    assert all(isinstance(reason, str) and reason.strip() for reason in conftest.LONG_TESTS.values())
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test\n" in ci and "make test-long" in ci
    makefile = (ROOT / "Makefile").read_text()
    assert '-m "not serial and not long"' in makefile and '-m "long and not serial"' in makefile
