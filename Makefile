# make demo : set everything up and run the default scenario
# make test : set everything up and run the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv fmus demo test lint bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

fmus: venv
	$(BIN)/auvsync build --out fmus --vehicles 3 4

demo: fmus
	$(BIN)/auvsync run case1 --out out/demo --plot

test: fmus
	$(BIN)/python -m pytest

lint: venv
	$(BIN)/ruff check src orchestrator tests benchmarks

bench: fmus
	$(BIN)/python benchmarks/bench.py

clean:
	rm -rf out fmus/*.fmu
