"""``roboseg trials``: a trial series from a plan, with reset prompts, a crash-safe results log and resume.

- ``roboseg trials PLAN.yaml --out DIR [--unattended] [--resume] [--quiet]``: runs every trial of the plan (see
  ``roboseg.runtime.trials`` for the format). Between trials it prompts the operator to reset the scene (run / skip /
  quit) and, after each, to keep or retry it; on the real cell it asks whether the fingers held the target part.
  In the twin the scene resets itself (a new seeded placement per trial) and part success comes from the finger
  contacts. Each trial's line is appended to ``DIR/results.jsonl`` and fsync'ed at once; ``--resume`` continues
  with the trials that have no line yet.
- ``roboseg trials report DIR``: the per-condition table (Markdown + CSV) and bar chart from ``results.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
from pathlib import Path

from roboseg.errors import ConfigError

log = logging.getLogger("roboseg.trials")


def _ask(prompt: str, choices: dict[str, str], default: str) -> str:
    """One-letter choice from the terminal ('' = the default)."""
    keys = "/".join(f"[{k}]{v}" if k else f"[Enter] {v}" for k, v in choices.items())
    while True:
        try:
            ans = input(f"{prompt}\n  {keys}: ").strip().lower()
        except EOFError:
            return "q"
        if ans == "":
            return default
        if ans[:1] in choices:
            return ans[:1]
        print(f"  please answer one of: {', '.join(k or 'Enter' for k in choices)}")


def _report(args) -> int:
    from roboseg.runtime.trials import PLAN_COPY, RESULTS_FILE, load_plan
    from roboseg_app.report.trials_report import SUMMARY_CSV, SUMMARY_PNG, write_summary

    out = Path(args.dir)
    if not (out / RESULTS_FILE).exists():
        raise ConfigError(f"{out}: no {RESULTS_FILE} (is this the --out folder of `roboseg trials`?)")
    plan = load_plan(out / PLAN_COPY) if (out / PLAN_COPY).exists() else None
    md, _rows = write_summary(out, plan)
    print(md)
    print(f"tables: {out / 'summary.md'}, {out / SUMMARY_CSV}; chart: {out / SUMMARY_PNG}")
    return 0


def _aside(run_dir: Path, why: str) -> None:
    """Keep the folder of a trial that did not get recorded (crash, retry) under a new name."""
    if not run_dir.exists():
        return
    k = 1
    while (dest := run_dir.with_name(f"{run_dir.name}.{why}-{k}")).exists():
        k += 1
    shutil.move(str(run_dir), str(dest))
    log.info("kept the unrecorded trial folder as %s", dest)


def _series(args) -> int:
    import yaml

    from roboseg.runtime.context import RunRequest
    from roboseg.runtime.trials import (PLAN_COPY, RESULTS_FILE, RUNS_DIR, all_trials, append_result, load_plan,
                                        pending_trials, plan_digest, read_results, result_record)
    from roboseg_app.commands.run import execute_run, summary_line
    from roboseg_app.config import config_from_args
    from roboseg_app.report.trials_report import SUMMARY_PNG, write_summary

    plan_path = Path(args.plan)
    plan = load_plan(plan_path)
    cfg = config_from_args(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / RESULTS_FILE
    done = read_results(results_path, repair=True)
    copy = out / PLAN_COPY
    if done and not args.resume:
        raise ConfigError(f"{out} already has {len(done)} recorded trial(s); pass --resume to continue them, or "
                          "choose a new --out")
    if copy.exists() and args.resume and plan_digest(load_plan(copy)) != plan_digest(plan):
        raise ConfigError(f"{plan_path} differs from the plan the results in {out} were recorded with "
                          f"({copy}); resume with that plan or choose a new --out")
    copy.write_text(yaml.safe_dump(plan.model_dump(mode="json"), sort_keys=False))
    attended = not args.unattended
    if attended and not sys.stdin.isatty():
        raise ConfigError("no terminal to prompt the operator on: pass --unattended (the twin resets itself)")
    trials = all_trials(plan)
    pending = pending_trials(plan, done)
    print(f"trial series: {len(plan.conditions)} conditions, {len(trials)} trials; {len(done)} recorded, "
          f"{len(pending)} to run -> {results_path}")
    sim = cfg.profile == "sim"
    quit_now = False
    for n, t in enumerate(pending):
        c = t.spec
        head = (f"\n=== trial {len(trials) - len(pending) + n + 1}/{len(trials)}: condition {t.condition} "
                f"({c.label}), repeat {t.repeat + 1}/{c.repeats}, seed {t.seed} ===")
        print(head, flush=True)
        run_dir = out / RUNS_DIR / t.run_dir_name()
        while True:
            if attended:
                reset = ("the twin resets itself: new placement from the seed" if sim else
                         f"reset the scene: put the {c.object_name} in the placement region, arm clear")
                choice = _ask(f"{reset}; task {c.task!r}, target {c.target!r}",
                              {"": "run", "s": "skip", "q": "quit"}, "")
                if choice == "q":
                    quit_now = True
                    break
                if choice == "s":
                    rec = result_record(t, {"failure_reason": "skipped by the operator"}, "", 0.0, status="skipped")
                    append_result(results_path, rec)
                    print("skipped (recorded)")
                    break
            _aside(run_dir, "aborted")  # a folder without a result line: the trial that was in progress at a crash
            object_file = c.object_file
            if object_file is not None and not Path(object_file).is_absolute():
                cand = plan_path.parent / object_file
                object_file = str(cand if cand.exists() else Path(object_file))
            request = RunRequest(task=c.task, object_name=c.object_name, seed=t.seed, object_file=object_file,
                                 judge_parts=[c.target])
            tcfg = cfg.model_copy(update={"seed": t.seed})
            t0 = time.perf_counter()
            try:
                result = execute_run(tcfg, request, run_dir, progress_stream=False if args.quiet else None,
                                     quiet_console=args.verbose == 0)
            except Exception as exc:  # noqa: BLE001 - a bug in one trial is recorded; the series goes on
                log.exception("trial %s crashed", t.key)
                saved = run_dir / "result.json"
                result = json.loads(saved.read_text()) if saved.exists() else {
                    "status": "crashed", "failure_reason": f"{type(exc).__name__}: {exc}"}
                result["status"] = "crashed"
            dt = time.perf_counter() - t0
            print(f"trial result: {summary_line(result)} ({dt:.0f} s)", flush=True)
            if result.get("status") == "interrupted":
                print("interrupted: this trial is not recorded; resume later with --resume")
                _aside(run_dir, "interrupted")
                quit_now = True
                break
            part_override = None
            note = ""
            if not sim and attended and result.get("physical_success"):
                ans = _ask(f"did the fingers hold the {c.target!r}?", {"y": "yes", "n": "no"}, "y")
                part_override, note = ans == "y", "part success confirmed by the operator"
            if attended:
                choice = _ask("keep this result?", {"": "keep", "r": "retry (discard it)", "q": "keep and quit"}, "")
                if choice == "r":
                    _aside(run_dir, "discarded")
                    continue
                quit_now = choice == "q"
            append_result(results_path, result_record(t, result, str(run_dir.relative_to(out)), dt,
                                                      part_success_override=part_override, note=note))
            break
        if quit_now:
            break
    md, _rows = write_summary(out, plan)
    left = len(pending_trials(plan, read_results(results_path)))
    print("\n" + md)
    print(f"chart: {out / SUMMARY_PNG}; results: {results_path}" +
          (f"; {left} trial(s) left: continue with --resume" if left else ""))
    return 0 if not left else 3


def _main(args) -> int:
    if args.plan == "report":
        if not args.rest:
            raise ConfigError("usage: roboseg trials report DIR")
        args.dir = args.rest[0]
        return _report(args)
    if args.rest:
        raise ConfigError(f"unexpected arguments {args.rest}; usage: roboseg trials PLAN.yaml --out DIR")
    if not args.out:
        raise ConfigError("--out DIR is required: the folder for results.jsonl and the run folders")
    return _series(args)


def register(sub) -> None:
    p = sub.add_parser("trials", help="a trial series from a plan (or `trials report DIR`: its tables and chart)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("plan", metavar="PLAN.yaml", help="trial plan (or the word 'report' followed by DIR)")
    p.add_argument("rest", nargs="*", help=argparse.SUPPRESS)
    p.add_argument("--out", metavar="DIR", help="folder for results.jsonl, plan.yaml, runs/ and the tables")
    p.add_argument("--unattended", action="store_true", help="no prompts (the twin resets itself between trials)")
    p.add_argument("--resume", action="store_true", help="continue a series: run only the trials without a result")
    p.add_argument("--quiet", action="store_true", help="one line per trial instead of per-stage progress")
    p.set_defaults(handler=_main)
