# make demo : set everything up and run the default scenario
# make test : set everything up and run the test suite's short profile, on every core (pytest-xdist), then the serial tests
# make test-long : the long profile: the long studies make test leaves out, the seams and random fleets at length (CI runs both)
# make test-fast : the unit tests of the pure code, no FMU built (under a minute)
# make fuzz : the fuzzed scenario files' full profile (make test runs a tenth of its examples; CI runs both)
# make test-portable : the golden and exactness tests again, with other CPU variants of libm, numpy SIMD and BLAS
# make house : module and function sizes, the import graph, and the breaches of the house rules (fails on one)
# make docs : the documentation site (MkDocs, Material theme) into site/, its reference generated from the code
# make docs-serve : the same site served at http://127.0.0.1:8000/ (search works there, not from file://)
# make mutation : mutation score of the fast unit tests (mutmut; long, CPU heavy; not part of make test)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# pytest-xdist workers of make test and make test-fast, and how those two deal the tests to them: a module's tests to
# one worker (loadscope), so that a module's fixtures (its runs, its FMUs) are made once, not once per worker (the long
# profiles deal test by test: a few modules hold most of their time)
PYTEST_WORKERS ?= auto
PYTEST_DIST ?= loadscope
# pytest keeps each test module with its asserts rewritten in tests/__pycache__ (13 s of each worker's collection), but
# only where Python writes bytecode: an environment's PYTHONDONTWRITEBYTECODE is not passed on
unexport PYTHONDONTWRITEBYTECODE
# the files of the tests that run alone, after the parallel part (SERIAL_TEST_FILES of tests/conftest.py)
SERIAL_TESTS := tests/test_campaign_runs.py tests/test_campaign_seeds.py tests/test_campaign_security.py

.PHONY: venv fmus demo test test-long test-fast test-portable fuzz seams-long c-random-long lint house docs docs-serve bench mutation clean system-deps

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,campaign,docs]'
	touch $(STAMP)

# ecospy (a test host) needs Intel TBB's runtime, the report's browser test (tests/test_report.py) Debian's
# chromium and chromium-driver (/usr/bin/chromium, /usr/bin/chromedriver), the C FMUs' other platforms
# (auvsync build --impl c, tests/test_c_platforms.py) the cross compilers of arm64 Linux and 64-bit Windows,
# qemu-user and wine64; as root, install what is missing
system-deps:
	@missing=""; \
	ldconfig -p 2>/dev/null | grep -q 'libtbb.so.12' || missing="$$missing libtbb12"; \
	[ -x /usr/bin/chromium ] || missing="$$missing chromium"; \
	[ -x /usr/bin/chromedriver ] || missing="$$missing chromium-driver"; \
	command -v aarch64-linux-gnu-gcc >/dev/null || missing="$$missing gcc-aarch64-linux-gnu libc6-dev-arm64-cross"; \
	command -v x86_64-w64-mingw32-gcc >/dev/null || missing="$$missing gcc-mingw-w64-x86-64"; \
	command -v qemu-aarch64 >/dev/null || missing="$$missing qemu-user"; \
	command -v wine >/dev/null || missing="$$missing wine64"; \
	if [ -z "$$missing" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "system-deps: installing the Debian package(s)$$missing with apt-get, as root (see the comment above)" >&2; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	else echo "warning:$$missing missing and cannot be installed here (not root): the ecospy tests fail, the browser test and the C FMUs' other platforms are skipped" >&2; fi

fmus: venv
	$(BIN)/auvsync build --out fmus --vehicles 3 4

demo: fmus
	$(BIN)/auvsync run case1 --out out/demo --plot
	@echo "demo: the results are in out/demo/; to use auvsync in this shell: . $(BIN)/activate"

# the suite on every core (pytest-xdist; the FMUs built once for all workers), then the tests marked serial
# alone; each part ends with its 15 slowest tests.  PYTEST_WORKERS=1 for one process.
# The short profile: the tests marked long (tests/conftest.py LONG_TESTS) are make test-long's, and the
# fuzzed files run a tenth of their examples (make fuzz: all of them).
test: system-deps fmus
	AUVSYNC_FUZZ=quick $(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist $(PYTEST_DIST) -m "not serial and not long"
	$(BIN)/python -m pytest -m "serial and not long" $(SERIAL_TESTS) || [ $$? = 5 ]  # (5: none marked)

# the long profile: the tests marked long (the random fleets at length among them), then the seams test's
# long profile (make test runs its short one)
test-long: system-deps fmus
	AUVSYNC_C_RANDOM=long $(BIN)/python -m pytest -n $(PYTEST_WORKERS) -m "long and not serial"
	$(BIN)/python -m pytest -m "long and serial" $(SERIAL_TESTS) || [ $$? = 5 ]
	AUVSYNC_SEAMS=long $(BIN)/python -m pytest -n $(PYTEST_WORKERS) tests/test_seams.py

# the unit tests of the pure code (the files tests/conftest.py lists, less any test that builds an FMU)
test-fast: venv
	AUVSYNC_FAST_TESTS=1 $(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist $(PYTEST_DIST) -q

# as on another x86-64 machine: glibc's plain libm, numpy without its dispatched SIMD, generic BLAS kernels
test-portable: system-deps fmus
	$(BIN)/python tests/portable.py -n $(PYTEST_WORKERS)

# the fuzzed scenario files' full profile (about 1,300 examples, a fixed seed; tests/test_fuzz.py), and the
# separation sweep's 300 random fleets (make test runs 60)
fuzz: venv
	AUVSYNC_FUZZ=ci $(BIN)/python -m pytest -n $(PYTEST_WORKERS) tests/test_fuzz.py tests/test_separation.py

# the seams test's long profile: every scenario to t = 30 s, a campaign on each (about 4 min here)
seams-long: system-deps fmus
	AUVSYNC_SEAMS=long $(BIN)/python -m pytest tests/test_seams.py

# the random scenarios' long profile: many random fleets to t = 30 s, C FMUs against Python FMUs
c-random-long: system-deps fmus
	AUVSYNC_C_RANDOM=long $(BIN)/python -m pytest tests/test_c_random.py

lint: venv
	$(BIN)/ruff check src orchestrator tests benchmarks

# the rules (sizes, floors of imports, package docstrings, pyproject's packages) are the table at the top of tests/house.py
house: venv
	$(BIN)/python tests/house.py

# the site of docs/ with mkdocs.yml: guides, and the reference pages generated from the code (orchestrator/docgen);
# strict: a broken link or a missing page fails it.  Open site/index.html (every page and link works from file://;
# search needs a server: make docs-serve); nothing is fetched from the web.
docs: venv
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

docs-serve: venv
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

bench: fmus
	$(BIN)/python benchmarks/bench.py

# mutmut over src/auvsync_core and src/sync_fmu against the fast unit tests ([tool.mutmut] in pyproject.toml);
# prints the score and the surviving mutants; equivalent ones are listed in tests/mutation_equivalent.txt
MUTATION_ARGS ?=
mutation: venv
	$(BIN)/python -c "import mutmut" 2>/dev/null || $(BIN)/python -m pip install --quiet -c constraints.txt -e '.[mutation]'
	nice $(BIN)/python benchmarks/mutation.py $(MUTATION_ARGS)

clean:
	rm -rf out fmus/*.fmu mutants
