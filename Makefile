# RoboSeg: `make run` runs the main job, `make test` runs the test suite.
# Both bootstrap everything they need (system packages, .venv, pip packages).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
OBJECT ?= mug
TASK ?= lift the mug by its handle
SEED ?= 0
OUT ?= out/run-$(OBJECT)-$(SEED)

.PHONY: setup run test bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $@

# The main job: one full simulated task run (discover, scan + map, grasp by the task's part, verify) into $(OUT);
# an earlier run folder of this target at $(OUT) is replaced.
run: setup
	@if [ -f "$(OUT)/result.json" ]; then rm -rf "$(OUT)"; fi
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/roboseg run --object $(OBJECT) --task "$(TASK)" --seed $(SEED) --out $(OUT)

test: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) -m pytest -q tests

bench: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) -m benchmarks

clean:
	rm -rf $(VENV) out
