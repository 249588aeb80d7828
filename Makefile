# animtool: `make demo` sets up .venv and runs the default job; `make test` runs the tests, `make test-fast`
# those not marked slow; `make bench` the speed targets (BENCH_ARGS="--table --tests": also the long ones).
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast bench clean blender-venv test-blender

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,plots]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/animtool generate --force

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

blender-venv:
	tools/blender_venv.sh

test-blender: $(STAMP) blender-venv
	$(BIN)/python -m pytest -q -m blender

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[bench]'
	$(BIN)/python bench/run.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) .venv-blender out build *.egg-info
