# Everyday tasks. Each target creates the virtual environment it needs.
#
# The README's two commands install from the locks in requirements/ (exact versions with
# their hashes, resolved by uv for Python 3.11 to 3.13), so a fresh clone installs the same
# tools on any day. `make lock` resolves them again; `make test-latest` runs the suite on the
# newest versions the ranges in pyproject.toml allow (what `pip install possearch` gets).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results/paper
LOCKS := requirements
UV_VERSION := 0.13.15
# the Pythons `make test-pythons` runs the fast tests on (each that the machine has)
PYTHON_VERSIONS ?= 3.11 3.12 3.13
PYTEST_WORKERS ?= auto

# An editable install leaves possearch's own modules without bytecode, and where
# PYTHONDONTWRITEBYTECODE is set (CI images, Docker) every process compiles them from source
# again (~0.1 s a process: a tenth of a warm `possearch run`). Compiled once here; a module
# edited later is compiled in memory as usual (its stale file is ignored).
BYTECODE = $(BIN)/python -m compileall -q src/possearch

.PHONY: reproduce test lint bench venv clean browser lock test-latest test-pythons docs

$(BIN)/python:
	$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "possearch needs Python 3.11 or newer")'
	$(PYTHON) -m venv $(VENV)

# the locked tools: installed once per change of the lock (a stamp in the venv)
$(VENV)/.test-lock: $(LOCKS)/test.lock pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCKS)/test.lock
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BYTECODE)
	$(BIN)/python -m pip check
	touch $@

$(VENV)/.reproduce-lock: $(LOCKS)/reproduce.lock pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCKS)/reproduce.lock
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BYTECODE)
	touch $@

venv: $(VENV)/.test-lock

## reproduce: the paper's Monte Carlo comparison (100 runs x 3 methods x 220 steps) into $(OUT)
reproduce: $(VENV)/.reproduce-lock
	$(BIN)/possearch experiment --preset paper --out $(OUT) --resume
	@echo "figures and report.md are in $(OUT)"

## browser: Debian's headless Chromium for the viewer test, when missing (.ci/chromium.sh)
browser:
	bash .ci/chromium.sh

## test: lint, type-check and the whole test suite (slow end-to-end tests included), in
## parallel on every core
test: venv browser
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy src
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS)

## docs: the documentation site into site/ (MkDocs, Material theme, offline), warnings as
## errors; the configuration reference is generated from the schema first
docs: venv
	$(BIN)/python docs/gen_config_reference.py
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	@echo "the site is in site/ (open site/index.html)"

lint: venv
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy src

## lock: resolve requirements/*.lock again from pyproject.toml (uv, pinned; needs the index)
.venv-uv/bin/uv:
	$(PYTHON) -m venv .venv-uv
	.venv-uv/bin/python -m pip install --quiet uv==$(UV_VERSION)

lock: .venv-uv/bin/uv
	cd $(LOCKS) && ../.venv-uv/bin/uv pip compile ../pyproject.toml build.in --extra dev \
	    --universal --python-version 3.11 --generate-hashes --upgrade --quiet -o test.lock
	cd $(LOCKS) && ../.venv-uv/bin/uv pip compile ../pyproject.toml build.in --extra plot \
	    --universal --python-version 3.11 --generate-hashes --upgrade --quiet -c test.lock -o reproduce.lock
	@echo "requirements/*.lock resolved again: run make test before committing them"

## test-latest: the whole suite on the newest versions pyproject.toml's ranges allow
## (its own venv, .venv-latest): what a `make lock` would bring, before it is committed
test-latest: browser
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade -e '.[dev]'
	.venv-latest/bin/python -m pip list --format=freeze > .venv-latest/versions.txt
	@echo "versions: .venv-latest/versions.txt"
	.venv-latest/bin/ruff check src tests benchmarks
	.venv-latest/bin/ruff format --check src tests benchmarks
	.venv-latest/bin/mypy src
	.venv-latest/bin/python -m pytest -q -n $(PYTEST_WORKERS)

## test-pythons: the fast tests (not marked slow) on each Python of $(PYTHON_VERSIONS) the
## machine has (.ci/find-python.sh), each in its own venv (.venv-3.X) installed from the lock
test-pythons:
	@ran=""; failed=""; for v in $(PYTHON_VERSIONS); do \
	    py="$$(bash .ci/find-python.sh $$v)"; \
	    if [ -z "$$py" ]; then echo "== Python $$v: not on this machine"; continue; fi; \
	    echo "== Python $$v: $$py ($$($$py --version))"; \
	    if $(MAKE) --no-print-directory VENV=.venv-$$v PYTHON=$$py .venv-$$v/.test-lock && \
	       .venv-$$v/bin/python -m pytest -q -n $(PYTEST_WORKERS) -m "not slow" \
	           -p no:cacheprovider; then ran="$$ran $$v"; else failed="$$failed $$v"; fi; \
	done; \
	if [ -n "$$failed" ]; then echo "fast tests FAILED on Python$$failed (passed on:$$ran)"; exit 1; fi; \
	if [ -z "$$ran" ]; then echo "none of Python $(PYTHON_VERSIONS) is on this machine"; exit 1; fi; \
	echo "fast tests passed on Python$$ran"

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
	$(BIN)/python benchmarks/drift.py
	$(BIN)/python benchmarks/airspace.py
	$(BIN)/python benchmarks/performance.py

clean:
	rm -rf $(VENV) .venv-latest .venv-uv .venv-3.* build dist src/*.egg-info \
	    .pytest_cache .mypy_cache .ruff_cache
