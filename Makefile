# mssr: the two commands of the README, plus benchmarks.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
DEMO_DIR ?= demo-output

.PHONY: test demo bench lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Reinstall only when the project metadata changes.
$(VENV)/.dev-installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev,plot]'
	touch $@

$(VENV)/.demo-installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[plot]'
	touch $@

test: $(VENV)/.dev-installed
	$(BIN)/ruff check .
	$(BIN)/mypy --strict src
	$(BIN)/python -m pytest -q
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q -m kernel -p no:cacheprovider

demo: $(VENV)/.demo-installed
	$(BIN)/mssr demo --plot-dir $(DEMO_DIR)

bench: $(VENV)/.dev-installed
	$(BIN)/mssr bench

lint: $(VENV)/.dev-installed
	$(BIN)/ruff check .
	$(BIN)/mypy --strict src

clean:
	rm -rf $(VENV) build dist *.egg-info src/*.egg-info $(DEMO_DIR)
