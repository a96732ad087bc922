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

# make test installs Debian's chromium for the results page's browser test where it runs as root with apt-get
# (as CI does); `make test BROWSER=` leaves the system alone, and the browser test then says why it skips.
BROWSER ?= chromium

.PHONY: run test test-fast bench browser screenshot clean-venv

# The tested versions (constraints.txt) pin every package the install resolves.
# pip prints each package as it goes: a first setup takes a few minutes, and is never silent for long.
$(STAMP): pyproject.toml constraints.txt
	@echo "make: setting up $(VENV) with the tested versions (constraints.txt); a first setup takes a few minutes"
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --progress-bar off $(PIP_INDEX) -c constraints.txt -e '.[test]'
	touch $@

# The highway's every table and figure, then the double integrator's learned safe sets against the true ones.
run: $(STAMP)
	@echo "make: each job logs under results/logs/; follow a member in training with tail -f results/logs/train/seed1.log"
	$(BIN)/snakemake -c$(CORES) all
	$(BIN)/snakemake -c$(CORES) known_answer --configfile configs/double_integrator.yaml

test: $(STAMP) browser
	$(BIN)/python -m pytest -q

browser:
	@if [ -z "$(BROWSER)" ] || command -v chromium >/dev/null || command -v chromium-browser >/dev/null \
	  || command -v google-chrome >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "make: installing Debian's $(BROWSER) for the browser test (make test BROWSER= skips this)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
	    $(BROWSER) >/dev/null; \
	else echo "make: no chromium here and no root apt-get to install it; the browser test will skip"; fi

# A screenshot of the results page that `make run` built.
screenshot: $(STAMP)
	$(BIN)/python -m hjcp.report.browser results/index.html results/index.png

# The unit tests alone, without the workflow runs and real trainings (marked slow): about a minute.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

bench: $(STAMP)
	$(BIN)/python -m hjcp.lab.bench rollout

clean-venv:
	rm -rf $(VENV)
