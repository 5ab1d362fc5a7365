# mssr: the two commands of the README, plus benchmarks.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
DEMO_DIR ?= demo-output
# pytest processes (pytest-xdist; each test file runs whole in one of them)
TEST_WORKERS ?= 2
# the files holding `kernel` tests (re-run without JIT): collecting only these halves that pass
KERNEL_TEST_FILES = $(shell grep -l 'mark\.kernel' tests/test_*.py)

.PHONY: test demo bench lint clean

# pip's own progress (Collecting, Downloading, Installing) is shown: a first install takes
# about a minute with a warm pip cache, several without.
PIP := $(BIN)/python -m pip install --disable-pip-version-check --progress-bar on

$(BIN)/python:
	@echo "== creating the virtual environment $(VENV) with $(PYTHON)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --upgrade pip

# Reinstall only when the project metadata changes.
$(VENV)/.dev-installed: pyproject.toml | $(BIN)/python
	@echo "== installing mssr with its test and plot tools into $(VENV)"
	@echo "   (numpy, numba, OpenCV, pymodbus, matplotlib, pytest, mypy, ruff, ...; a first"
	@echo "   install takes a minute or more, pip's progress follows)"
	$(PIP) -e '.[dev,plot]'
	touch $@

$(VENV)/.demo-installed: pyproject.toml | $(BIN)/python
	@echo "== installing mssr and what the demo needs into $(VENV)"
	@echo "   (numpy, numba, OpenCV, pymodbus, matplotlib; a first install takes a minute or"
	@echo "   more, pip's progress follows)"
	$(PIP) -e '.[plot]'
	touch $@

test: $(VENV)/.dev-installed
	$(BIN)/ruff check .
	$(BIN)/mypy --strict src
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q -m kernel -p no:cacheprovider $(KERNEL_TEST_FILES)

demo: $(VENV)/.demo-installed
	@echo "== running the paper's experiment (simulated robot, real drivers on virtual serial"
	@echo "   links; about 40 s, 1 min on the first run, which also compiles the numba kernels)"
	$(BIN)/mssr demo --plot-dir $(DEMO_DIR)

bench: $(VENV)/.dev-installed
	$(BIN)/mssr bench

lint: $(VENV)/.dev-installed
	$(BIN)/ruff check .
	$(BIN)/mypy --strict src

clean:
	rm -rf $(VENV) build dist *.egg-info src/*.egg-info $(DEMO_DIR)
