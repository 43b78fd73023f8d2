# Two entry points (README Quickstart): `make run` and `make test`.
# Both create .venv when it is missing and install torch==2.13.0 (CPU build) before the package,
# because an unconstrained torch resolve downloads a multi-GB CUDA build.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.h2g-installed
SUITE  ?= mini
METHOD ?= cosmoh2g
PYTEST_ARGS ?=

.PHONY: setup run test test-fast lint leaderboard clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

## The main job: evaluate a method on the default suite (generates the suite's data on first use).
## CosmoH2G runs from the checkpoint shipped in methods/cosmoh2g/checkpoints/ (no training needed).
run: $(STAMP)
	$(BIN)/h2g-bench run --method $(METHOD) --suite $(SUITE) --resume

## The test suite (slow tests included; CI runs exactly this).
test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS); rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

## Quick loop for development: skips the tests marked slow.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow" $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

leaderboard: $(STAMP)
	$(BIN)/h2g-bench leaderboard

clean-venv:
	rm -rf $(VENV)
