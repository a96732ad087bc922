# `make run` regenerates every table and figure; `make test` runs the test suite (`make test-fast` its unit tests).
# Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORES ?= 2

.PHONY: run test test-fast bench clean-venv

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

run: $(STAMP)
	$(BIN)/snakemake -c$(CORES) all

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The unit tests alone, without the workflow runs and real trainings (marked slow): about a minute.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

bench: $(STAMP)
	$(BIN)/python -m hjcp.lab.bench rollout

clean-venv:
	rm -rf $(VENV)
