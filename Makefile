# mi-envmap: set-up, demo, tests and benchmarks.
#   make demo       set up, then run the demo (outputs under out/)
#   make test       set up, then run every test, slow ones included (what CI runs)
#   make test-fast  the same without the tests marked slow
#   make bench      run the benchmarks in bench/
#   make clean      remove outputs and caches (make distclean also removes .venv)
# Set-up (target venv): .venv with the package installed editable with its test
# extras (again only when pyproject.toml changes), and a libLLVM >= 16 for Mitsuba's
# llvm_* variants (scripts/ensure-llvm.sh; installs Debian's libllvm19 as root).

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.mi-envmap-installed
PYTEST_ARGS ?=

.DEFAULT_GOAL := help
.PHONY: help venv demo test test-fast bench clean distclean

help:
	@sed -n '2,6s/^# \{0,1\}//p' Makefile

$(PY):
	@if ! $(PYTHON) -m venv $(VENV); then \
	    if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	        echo "python3 -m venv failed: installing Debian's python3-venv"; \
	        rm -rf $(VENV); \
	        DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv && \
	        $(PYTHON) -m venv $(VENV); \
	    else \
	        echo "error: '$(PYTHON) -m venv' failed; install python3-venv (Debian) or set PYTHON=" >&2; \
	        exit 1; \
	    fi; \
	fi

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	@touch $@

venv: $(STAMP)
	@bash scripts/ensure-llvm.sh

demo: venv
	$(VENV)/bin/mi-envmap demo --force

test: venv chromium
	$(PY) -m pytest -q $(PYTEST_ARGS)

test-fast: venv
	$(PY) -m pytest -q -m 'not slow' $(PYTEST_ARGS)

bench: venv
	@shopt -s nullglob; scripts=(bench/*.py); \
	if [ $${#scripts[@]} -eq 0 ]; then echo "bench: no scripts in bench/"; exit 0; fi; \
	for s in "$${scripts[@]}"; do echo "== $$s"; $(PY) "$$s" || exit 1; done

# --- browser for the report test (tests/test_report.py, slow) ---------------------
# Headless Chromium opens report.html; installs Debian's chromium + chromium-driver
# as root when missing (scripts/ensure-chromium.sh). Run by `make test`.
.PHONY: chromium
chromium:
	@bash scripts/ensure-chromium.sh
# --- end browser --------------------------------------------------------------------

clean:
	rm -rf out build .pytest_cache .hypothesis *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
