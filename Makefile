# Quick start:  make demo   (set up, then a ~12-minute question on 2 cores: does FM-DiT look, and what
#                            does a visual shift cost it? close_box, quick profile: 50 expert demos ->
#                            FM-DiT and its blind control trained side by side -> level0 / level2,
#                            30 paired episodes each -> tables with Wilson intervals, McNemar, costs)
#               make test   (set up, then run the test suite)
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl

.PHONY: setup demo test bench clean

$(BIN)/sfbench: pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first, from constraints.txt (the reference set): anything else pulls a multi-GB CUDA build
	$(BIN)/pip install -q -c constraints.txt torch
	$(BIN)/pip install -q -c constraints.txt -e ".[test,ray]"
	touch $@

setup: $(BIN)/sfbench

demo: setup
	$(BIN)/sfbench reproduce --task close_box --profile quick --policy fm_dit --policy fm_dit_blind \
	    -c level0 -c level2 --episodes 10 --train-jobs 2 --workers 2
	$(BIN)/sfbench table --task close_box --ci --compare fm_dit,fm_dit_blind --costs

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2 --dist loadfile

bench: setup
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) data *.egg-info
