# RoboSeg: `make run` runs the main job, `make test` runs the test suite.
# Both bootstrap everything they need (system packages, .venv, pip packages).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
OUT ?= out/demo
OBJECT ?= mug
SEED ?= 0

.PHONY: setup run test bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $@

run: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/roboseg sim scan --object $(OBJECT) --seed $(SEED) --out $(OUT)

test: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) -m pytest -q tests

bench: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) -m benchmarks

clean:
	rm -rf $(VENV) out
