# RoboSeg: `make run` runs the main job, `make test` runs the test suite.
# Both bootstrap everything they need (system packages, .venv, pip packages).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
OBJECT ?= mug
TASK ?= lift the mug by its handle
SEED ?= 0
OUT ?= out/run-$(OBJECT)-$(SEED)
EVAL_PLAN ?= default
EVAL_OUT ?= out/eval/$(notdir $(basename $(EVAL_PLAN)))

.PHONY: setup run test bench eval clean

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

# The evaluation suite (SPEC "Evaluation"): every experiment over the object library into one report,
# $(EVAL_OUT)/report.html. EVAL_PLAN: default (under 30 min on a 2-core CPU) or quick (under 3 min), or a YAML path.
# Every run scans afresh; `roboseg eval --reuse-scans` replays the recordings of an earlier run instead.
eval: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/roboseg eval $(EVAL_PLAN) --out $(EVAL_OUT)

bench: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) -m benchmarks

clean:
	rm -rf $(VENV) out
