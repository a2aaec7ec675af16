"""Experiment 4, trials: a trial series run by the trial runner of ``roboseg trials`` (unattended: the twin resets
itself), and its per-condition table (physical / part / both) with the failure reasons of the failed trials.
"""

from __future__ import annotations

import argparse
import logging
import shutil
from collections import Counter
from pathlib import Path

import yaml

log = logging.getLogger(__name__)

PLAN_INPUT = "eval_trial_plan.yaml"


def run_trials(trial_plan, out: Path, config_files: list[str], overrides: list[str], verbose: int = 0) -> dict:
    """Run ``trial_plan`` (a TrialPlan) into ``out`` through the trials command's series runner; returns the
    recorded trials, the per-condition rows and the failure reasons (all from ``out/results.jsonl``)."""
    from roboseg.runtime.trials import read_results, summarise
    from roboseg_app.commands.trials import _series

    if out.exists():  # the report's trials are this run's: an earlier series in the folder goes
        shutil.rmtree(out)
    out.mkdir(parents=True)
    plan_file = out / PLAN_INPUT
    plan_file.write_text(yaml.safe_dump(trial_plan.model_dump(mode="json"), sort_keys=False))
    args = argparse.Namespace(plan=str(plan_file), out=str(out), unattended=True, resume=False, quiet=True,
                              verbose=verbose, config=list(config_files), overrides=list(overrides), rest=[])
    code = _series(args)
    results = read_results(out / "results.jsonl")
    rows = summarise(trial_plan, results)
    reasons = Counter(r.get("failure_reason") or "?" for r in results if not r.get("success"))
    execution = [a for r in results for a in _attempt_execution_s(out, r)]
    return {"exit_code": code, "trials": results, "rows": [r.__dict__ for r in rows],
            "failure_reasons": dict(reasons.most_common()), "execution_s": execution,
            "scan_to_grasp_s": [t for r in results if (t := _scan_to_grasp_s(out, r)) is not None],
            "summary_png": "summary.png" if (out / "summary.png").exists() else None}


def _result_json(out: Path, rec: dict) -> dict | None:
    import json

    run_dir = rec.get("run_dir")
    p = out / run_dir / "result.json" if run_dir else None
    if p is None or not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return None


def _attempt_execution_s(out: Path, rec: dict) -> list[float]:
    res = _result_json(out, rec) or {}
    return [float(a["execution_s"]) for a in res.get("attempts") or [] if a.get("execution_s")]


# Stages of a run between the end of the scan and the selected grasp (result.json timings_s keys).
SCAN_TO_GRASP_STAGES = ("mapping", "resolve", "coverage", "grasp_proposal", "selection", "planning")


def _scan_to_grasp_s(out: Path, rec: dict) -> float | None:
    res = _result_json(out, rec)
    if not res or not res.get("selected_grasp"):
        return None
    t = res.get("timings_s") or {}
    return float(sum(t.get(k, 0.0) for k in SCAN_TO_GRASP_STAGES))
