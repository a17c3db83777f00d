# Everyday tasks. Each target creates the virtual environment it needs.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results/paper

.PHONY: reproduce test lint bench venv clean browser

$(BIN)/python:
	$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "possearch needs Python 3.11 or newer")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

venv: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'

## reproduce: the paper's Monte Carlo comparison (100 runs x 3 methods x 220 steps) into $(OUT)
reproduce: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[plot]'
	$(BIN)/possearch experiment --preset paper --out $(OUT) --resume
	@echo "figures and report.md are in $(OUT)"

## browser: Debian's headless Chromium for the viewer test, when missing (.ci/chromium.sh)
browser:
	bash .ci/chromium.sh

## test: lint, type-check and the whole test suite (slow end-to-end tests included)
test: venv browser
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy src
	$(BIN)/python -m pytest -q

lint: venv
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy src

## bench: the benchmark table (see README), then 0.1 and HEAD side by side
bench: venv
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/compare_versions.py
	$(BIN)/python benchmarks/fleet.py
	$(BIN)/python benchmarks/sweep.py
	$(BIN)/python benchmarks/profile.py
	$(BIN)/python benchmarks/planners.py
	$(BIN)/python benchmarks/cold_start.py
	$(BIN)/python benchmarks/accounting.py
	$(BIN)/python benchmarks/huge_sweep.py
	$(BIN)/python benchmarks/warm_run.py
	$(BIN)/python benchmarks/experiment_wall.py
	$(BIN)/python benchmarks/mcts_budget.py

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
