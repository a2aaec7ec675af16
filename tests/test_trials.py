"""Trial series: plan validation, the crash-safe results log, resume after a kill, per-condition tables."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from roboseg.errors import ConfigError
from roboseg.runtime.trials import (TrialPlan, all_trials, append_result, csv_table, load_plan, markdown_table,
                                    pending_trials, read_results, summarise)
from roboseg_app.cli import main

REPO = Path(__file__).resolve().parents[1]


def write_plan(path: Path, conditions: list[dict], seed: int = 0) -> Path:
    import yaml

    path.write_text(yaml.safe_dump({"seed": seed, "conditions": conditions}))
    return path


def test_plan_errors_name_the_key_and_the_file(tmp_path):
    bad = write_plan(tmp_path / "p.yaml", [{"object": "mug", "target": "mug handle", "repeats": 2}])
    with pytest.raises(ConfigError, match=r"p\.yaml.*conditions\.0\.task"):
        load_plan(bad)
    both = write_plan(tmp_path / "q.yaml", [{"object": "mug", "object_file": "x.glb", "task": "t", "target": "x"}])
    with pytest.raises(ConfigError, match="exactly one of object"):
        load_plan(both)
    (tmp_path / "r.yaml").write_text("conditions: [")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_plan(tmp_path / "r.yaml")
    with pytest.raises(ConfigError, match="repeats"):
        load_plan(write_plan(tmp_path / "s.yaml", [{"object": "mug", "task": "t", "target": "x", "repeats": 0}]))


def test_trials_have_distinct_seeds_and_resume_skips_recorded_ones():
    plan = TrialPlan.model_validate({"seed": 7, "conditions": [
        {"object": "mug", "task": "lift the mug by its handle", "target": "mug handle", "repeats": 3},
        {"object": "hammer", "task": "hand the hammer to a person", "target": "hammer head", "repeats": 2}]})
    trials = all_trials(plan)
    assert [t.key for t in trials] == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]
    assert len({t.seed for t in trials}) == 5 and trials[0].seed == 7
    left = pending_trials(plan, [{"condition": 0, "repeat": 0}, {"condition": 1, "repeat": 1}])
    assert [t.key for t in left] == [(0, 1), (0, 2), (1, 0)]


def test_results_log_survives_a_torn_last_line(tmp_path):
    p = tmp_path / "results.jsonl"
    append_result(p, {"condition": 0, "repeat": 0, "success": True})
    append_result(p, {"condition": 0, "repeat": 1, "success": False})
    with open(p, "a") as f:
        f.write('{"condition": 0, "repeat": 2, "succ')  # killed in the middle of a write
    assert [r["repeat"] for r in read_results(p)] == [0, 1]
    read_results(p, repair=True)
    assert p.read_text().endswith("}\n") and len(p.read_text().splitlines()) == 2
    append_result(p, {"condition": 0, "repeat": 2, "success": True})
    assert [r["repeat"] for r in read_results(p)] == [0, 1, 2]
    p.write_text('{"condition": 0}\nnot json\n{"condition": 1}\n')
    with pytest.raises(ConfigError, match="only the last line may be torn"):
        read_results(p)


def test_tables_count_per_condition():
    results = [
        {"condition": 0, "repeat": 0, "label": "mug", "physical_success": True, "part_success": True, "success": True},
        {"condition": 0, "repeat": 1, "label": "mug", "physical_success": True, "part_success": False,
         "success": False},
        {"condition": 0, "repeat": 2, "label": "mug", "status": "skipped", "physical_success": False,
         "part_success": None, "success": False},
        {"condition": 1, "repeat": 0, "label": "can", "physical_success": False, "part_success": False,
         "success": False},
    ]
    rows = summarise(None, results)
    assert [(r.trials, r.skipped, r.physical, r.part, r.both) for r in rows] == [(2, 1, 2, 1, 1), (1, 0, 0, 0, 0)]
    md = markdown_table(rows)
    assert "| 0 | mug | 2 (+1 skipped) | 2/2 (100 %) | 1/2 (50 %) | 1/2 (50 %) |" in md
    assert "**all conditions** | 3 (+1 skipped) | 2/3 (67 %) | 1/3 (33 %) | 1/3 (33 %)" in md
    csv = csv_table(rows).splitlines()
    assert csv[0].startswith("condition,label,trials") and csv[-1].startswith("all,all conditions,3,1,2,1,1")


def test_attended_series_needs_a_terminal(tmp_path, capsys):
    plan = write_plan(tmp_path / "p.yaml", [{"object": "mug", "task": "t", "target": "mug handle"}])
    assert main(["trials", str(plan), "--out", str(tmp_path / "o")]) == 2
    assert "--unattended" in capsys.readouterr().err


def _lines(p: Path) -> list[dict]:
    return read_results(p) if p.exists() else []


def test_killed_series_resumes_without_losing_or_repeating_a_trial(tmp_path):
    # tasks that name no part of the object: every trial is a real run that ends quickly (at task resolution)
    plan = write_plan(tmp_path / "plan.yaml", [
        {"object": "mug", "task": "polish the spaceship", "target": "mug handle", "repeats": 2},
        {"object": "bottle", "task": "polish the spaceship", "target": "bottle cap", "repeats": 2}])
    out = tmp_path / "series"
    cmd = [sys.executable, "-m", "roboseg_app.cli", "trials", str(plan), "--out", str(out), "--unattended", "--quiet",
           "--set", "sim.render_scale=0.25", "--set", "perception.discovery.cache_file=null"]
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(_lines(results)) < 1 and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)  # a crash, not a clean stop
    proc.wait(30)
    before = _lines(results)
    assert 1 <= len(before) < 4, f"the kill came too late to test anything ({len(before)} trials recorded)"
    # resuming without --resume is refused: nothing gets overwritten
    assert main(["trials", str(plan), "--out", str(out), "--unattended"]) == 2
    resumed = subprocess.run(cmd + ["--resume"], cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-2000:]
    after = _lines(results)
    keys = [(r["condition"], r["repeat"]) for r in after]
    assert sorted(keys) == [(0, 0), (0, 1), (1, 0), (1, 1)], keys  # none lost, none twice
    assert after[:len(before)] == before  # what was recorded before the crash is untouched
    for r in after:
        assert (out / r["run_dir"] / "result.json").exists()
        assert json.loads((out / r["run_dir"] / "result.json").read_text())["seed"] == r["seed"]
        assert r["failure_reason"].startswith("resolve:")
    assert "| **all conditions** | 4 |" in resumed.stdout
    for f in ("summary.md", "summary.csv", "summary.png", "plan.yaml"):
        assert (out / f).exists()
    assert main(["trials", "report", str(out)]) == 0


def test_operator_can_retry_skip_and_quit_between_trials(tmp_path, monkeypatch, capsys):
    plan = write_plan(tmp_path / "plan.yaml", [
        {"object": "mug", "task": "polish the spaceship", "target": "mug handle", "repeats": 3}])
    out = tmp_path / "attended"
    answers = iter(["", "r",    # trial 1: run it, then discard the result and retry
                    "", "",     # trial 1 again: run, keep
                    "s",        # trial 2: skip (recorded as skipped)
                    "q"])       # trial 3: quit before running it
    prompts = []

    def operator(prompt=""):
        prompts.append(prompt)
        return next(answers)

    monkeypatch.setattr("builtins.input", operator)
    monkeypatch.setattr("sys.stdin.isatty", lambda: True)
    code = main(["trials", str(plan), "--out", str(out), "--quiet", "--set", "sim.render_scale=0.25",
                 "--set", "perception.discovery.cache_file=null"])
    assert code == 3  # trials left: resume later
    assert any("twin resets itself" in p for p in prompts) and any("keep this result" in p for p in prompts)
    recs = read_results(out / "results.jsonl")
    assert [(r["repeat"], r["status"]) for r in recs] == [(0, "failure"), (1, "skipped")]
    assert (out / "runs" / "c00_r00_mug.discarded-1" / "result.json").exists()  # the retried attempt is kept aside
    assert (out / "runs" / "c00_r00_mug" / "result.json").exists()
    assert "1 trial(s) left: continue with --resume" in capsys.readouterr().out
