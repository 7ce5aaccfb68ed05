# Quick start:  make demo   (set up, then reproduce close_box end to end at the `test` profile:
#                            demos -> train the five baselines -> all eight conditions -> tables)
#               make test   (set up, then run the test suite)
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl

.PHONY: setup demo test bench clean

$(BIN)/sfbench: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first, pinned: anything else pulls a multi-GB CUDA build
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[test,ray]"
	touch $@

setup: $(BIN)/sfbench

demo: setup
	$(BIN)/sfbench reproduce --task close_box --profile test --train-jobs 2

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

bench: setup
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) data *.egg-info
