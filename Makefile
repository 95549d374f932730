# Two commands on a fresh machine with Python 3.11 and pip:
#   make demo   - run the main job on a built-in example
#   make test   - lint (ruff) and run the whole test suite
#   make bench  - every benchmark table (minutes; not part of the tests): the optimiser, fitting,
#                 fitting on real recordings (../shared/realdata), editing, rigid mode and batch runs;
#                 each writes its benchmarks/results*.json
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
TSTAMP := $(VENV)/.installed-test

.PHONY: demo test bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[plot,export]'  # every file the demo writes: figures and exports
	touch $@

$(TSTAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

demo: $(STAMP)
	$(BIN)/affmotion demo

test: $(TSTAMP)
	$(BIN)/ruff check src tests benchmarks scripts
	$(BIN)/ruff format --check src tests benchmarks scripts
	MPLBACKEND=Agg $(BIN)/python -m pytest

BENCHES := bench bench_fit bench_fit_real bench_edit bench_rigid bench_batch bench_export

bench: $(TSTAMP)
	set -e; for b in $(BENCHES); do $(BIN)/python benchmarks/$$b.py; done

clean:
	rm -rf $(VENV) build src/*.egg-info
