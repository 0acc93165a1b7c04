# The two README commands: `make demo` and `make test`. Both create .venv/ on first use.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test lint typecheck check bench wheel-check mutate clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH (or PYTHON=...)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/forceplan demo exp1 --fast

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy

check: test lint typecheck

wheel-check:
	PYTHON=$(PYTHON) scripts/check_wheel.sh

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

# Mutation testing (mutmut, [tool.mutmut] in pyproject.toml) of the control core, the EGM codec
# and the supervisor against the fast unit tests; not in CI: all of it takes hours on 2 cores.
# Narrow it with mutant-name globs: make mutate MUTANTS='forceplan.service.core.law.*'
MUTANTS ?=
mutate: $(STAMP)
	$(BIN)/mutmut run $(MUTANTS)
	$(BIN)/mutmut results

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache mutants
