# The two commands: `make run` (the embedded default: simulator + controller on loopback) and
# `make test` (lint, types, the whole test suite). Both create .venv and install what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test bench lint clean

RUN_STAMP := $(VENV)/.run-stamp
TEST_STAMP := $(VENV)/.test-stamp

# what running needs: hsoc and its dependencies (first time only: a line per phase says which).
# A current pip goes into the venv straight from $(PYTHON)'s own (pip >= 22.3: --python), not
# after Python's bundled one (23.2), which installs the rest 5-10 s slower; without a usable
# pip outside, ensurepip puts the bundled one in and it upgrades itself (docs/PERFORMANCE.md,
# Start-up).
$(RUN_STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "hsoc needs Python >= 3.11")'
	@echo "make: creating $(VENV) ($$($(PYTHON) --version))"
	@$(PYTHON) -m venv --without-pip $(VENV)
	@echo "make: installing a current pip into it"
	@$(PYTHON) -m pip --python $(BIN)/python install -q --upgrade pip 2>/dev/null \
		|| { $(BIN)/python -m ensurepip >/dev/null && $(BIN)/python -m pip install -q --upgrade pip; }
	@echo "make: installing hsoc and its dependencies (numpy, numba, eclipse-zenoh, fastapi, ...)"
	@$(BIN)/python -m pip install -q -e .
	@touch $@

# and the test tools, matplotlib for the paper bench's plots
$(TEST_STAMP): $(RUN_STAMP)
	@echo "make: installing the test tools (pytest, ruff, mypy, playwright, ...) and matplotlib"
	@$(BIN)/python -m pip install -q -e '.[test,plots]'
	@touch $@

run: $(RUN_STAMP)
	@echo "make: starting hsoc up (the dashboard's address follows; Ctrl-C stops it)"
	@$(BIN)/hsoc up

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
