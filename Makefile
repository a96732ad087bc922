# `make run` regenerates every table and figure; `make test` runs the test suite (`make test-fast` its unit tests).
# Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORES ?= 2
# Where pip also looks for torch. Empty: the default index, which gives a CPU wheel only where one is at hand
# (a CPU-only machine elsewhere may get the multi-GB CUDA build). For a CPU-only machine:
#   make run TORCH_INDEX=https://download.pytorch.org/whl/cpu
TORCH_INDEX ?=
PIP_INDEX := $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX),)

.PHONY: run test test-fast bench clean-venv

# The tested versions (constraints.txt) pin every package the install resolves.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(PIP_INDEX) -c constraints.txt -e '.[test]'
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
