# The two commands of the README: `make demo` and `make test`. Each sets up .venv itself.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed
PY := $(VENV)/bin/python
# Bytecode, and pytest's rewritten test modules, are cached under .venv even where the
# environment sets PYTHONDONTWRITEBYTECODE (the source tree stays clean): otherwise every
# pytest worker, CLI subprocess, meshcat server and notebook kernel compiles the sources
# again (collecting the suite: 10.5 s → 3.5 s per worker, measured on the 2-core machine).
export PYTHONPYCACHEPREFIX := $(abspath $(VENV))/pycache
export PYTHONDONTWRITEBYTECODE :=

.PHONY: demo test bench lint venv clean

venv: $(STAMP)

# (Re)install when .venv is missing or older than pyproject.toml.
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cbopt demo --out out

# tests/test_notebooks.py executes the notebooks (and checks that every figure is shown).
# One pytest-xdist worker per core, a test file's tests on one worker (its module fixtures
# built once): 8.8 → 5.8 min on the 2-core machine, every test passing either way.
test: $(STAMP)
	$(PY) -m pytest -n auto --dist loadfile tests

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	for b in benchmarks/[!_]*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy cbopt

clean:
	rm -rf $(VENV) out .pytest_cache
