# Two entry points (README Quickstart): `make run` and `make test`.
# Both create .venv when it is missing and install torch==2.13.0 (CPU build) before the package,
# because an unconstrained torch resolve downloads a multi-GB CUDA build; every other package comes at
# the version constraints.txt locks (the committed rows are bit-exact only under those versions).
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.h2g-installed
SUITE  ?= mini
METHOD ?= cosmoh2g
PYTEST_ARGS ?=

.PHONY: setup lock browser run test test-fast lint leaderboard site clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml constraints.txt
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

## Re-lock: resolve pyproject's ranges afresh in a scratch venv and write what it installed to
## constraints.txt (then re-check the committed rows before committing it).
lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock && .venv-lock/bin/python -m pip install --quiet --upgrade pip
	.venv-lock/bin/python -m pip install --quiet torch==2.13.0 && .venv-lock/bin/python -m pip install --quiet -e ".[dev]"
	{ sed -n '/^#/p' constraints.txt; .venv-lock/bin/python -m pip freeze --exclude-editable | sed 's/+cpu$$//'; } > constraints.txt.new
	mv constraints.txt.new constraints.txt && rm -rf .venv-lock

## Headless Chromium for the results-site test (Debian's package, where apt and root allow; else the
## test is skipped and says why).
browser:
	@command -v chromium >/dev/null 2>&1 || { if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null || echo "could not install chromium"; \
	  else echo "chromium not installed (needs root and apt-get): the results-site browser test will be skipped"; fi; }

## The main job: evaluate a method on the default suite (generates the suite's data on first use).
## CosmoH2G runs from the checkpoint shipped in methods/cosmoh2g/checkpoints/ (no training needed).
run: $(STAMP)
	$(BIN)/h2g-bench run --method $(METHOD) --suite $(SUITE) --resume

## The test suite (slow tests included; CI runs exactly this).
test: $(STAMP) browser
	$(BIN)/python -m pytest -q $(PYTEST_ARGS); rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

## Quick loop for development: skips the tests marked slow.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow" $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

leaderboard: $(STAMP)
	$(BIN)/h2g-bench leaderboard

## The results as a static HTML site in site/ (open site/index.html); renders a small gallery.
site: $(STAMP)
	$(BIN)/h2g-bench report --out site

clean-venv:
	rm -rf $(VENV)
