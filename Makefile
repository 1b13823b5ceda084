# The two commands: `make run` (the embedded default: simulator + controller on loopback) and
# `make test` (lint, types, the whole test suite). Both create .venv and install what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test bench lint clean

RUN_STAMP := $(VENV)/.run-stamp
TEST_STAMP := $(VENV)/.test-stamp

# what running needs: hsoc and its dependencies
$(RUN_STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "hsoc needs Python >= 3.11")'
	@echo "make: creating $(VENV) and installing hsoc (first time only)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e .
	@touch $@

# and the test tools, matplotlib for the paper bench's plots
$(TEST_STAMP): $(RUN_STAMP)
	@echo "make: installing the test tools"
	$(BIN)/python -m pip install -q -e '.[test,plots]'
	@touch $@

run: $(RUN_STAMP)
	$(BIN)/hsoc up

test: $(TEST_STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest

bench: $(RUN_STAMP)
	$(BIN)/hsoc bench perf

lint: $(TEST_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
