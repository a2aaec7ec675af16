"""``run_eval``: the whole evaluation of a plan into one folder (recordings, trials, eval.json, report).

Order: the (object, seed) recordings are scanned and evaluated in ``plan.workers`` processes; then the runtime
profile is measured alone; then the trial series runs. The report is written last, from this run's results only.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import subprocess
import time
from pathlib import Path

log = logging.getLogger("roboseg.eval")

RECORDINGS_DIR = "recordings"
TRIALS_DIR = "trials"
WORK_DIR = "work"
PARTIAL_JSON = "eval.partial.json"
PROFILE_RECORDINGS = "profile"  # the profile's scan has its own settings: kept apart from the library scans


def _worker_init(level: int) -> None:
    from roboseg_app.cli import setup_logging

    setup_logging(1 if level <= logging.DEBUG else 0)
    _quiet_libraries()


def _quiet_libraries() -> None:
    """The per-frame chatter of the library modules would drown the evaluation's progress lines."""
    for name in ("roboseg.mapping", "roboseg.perception", "roboseg.scan", "roboseg.sim", "roboseg.motion",
                 "roboseg.grasping", "roboseg.runtime", "roboseg.objects", "trees", "roboseg.trials", "roboseg.run"):
        if logging.getLogger(name).level == logging.NOTSET and logging.getLogger().level > logging.DEBUG:
            logging.getLogger(name).setLevel(logging.WARNING)


def _git_commit() -> str | None:
    try:
        r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                           cwd=Path(__file__).resolve().parent)
        return r.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _load() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def run_eval(plan_path: str | Path, out: str | Path, *, profile: str = "sim", config_files=(), overrides=(),
             recordings: str | Path | None = None, reuse_scans: bool = False, verbose: int = 0) -> dict:
    """Run every experiment of the plan at ``plan_path`` into ``out``; returns the results dict (also in
    ``out/eval.json``) with ``report`` paths. ``reuse_scans``: replay recordings an earlier run made with the same
    scan settings instead of scanning again."""
    from roboseg_app.config import load_config
    from roboseg_app.eval.plan import load_eval_plan, overrides_list
    from roboseg_app.eval.recording_job import evaluate_recording
    from roboseg_app.eval.report import write_report

    t_start = time.perf_counter()
    plan = load_eval_plan(plan_path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rec_root = Path(recordings) if recordings else out / RECORDINGS_DIR
    user = list(overrides)
    lib_over = overrides_list(plan.config) + user
    prof_over = overrides_list(plan.profile.config) + user
    trial_over = overrides_list(plan.trials.config if plan.trials.config is not None else plan.config) + user
    lib_args = {"profile": profile, "files": [str(f) for f in config_files], "overrides": lib_over}
    prof_args = {**lib_args, "overrides": prof_over}
    load_config(**lib_args)  # bad overrides fail here, before anything runs
    load_config(**prof_args)
    results: dict = {"plan": plan.model_dump(mode="json"), "plan_file": str(plan_path), "overrides": lib_over,
                     "profile_overrides": prof_over, "trials_overrides": trial_over, "git_commit": _git_commit(),
                     "machine": {"cpus": os.cpu_count(), "load_before": _load(),
                                 "date": time.strftime("%Y-%m-%d %H:%M:%S")},
                     "stage_wall_s": {}, "recordings": [], "segmentation": [], "geometry": [], "grasping": []}
    _quiet_libraries()

    jobs = [{"object": o, "seed": s, "recordings": str(rec_root), "reuse_scans": reuse_scans,
             "plan": results["plan"], "config": lib_args}
            for o in plan.object_names for s in plan.seeds]
    log.info("evaluation %r: %d recordings (%d objects x %d seeds) in %d process(es) -> %s", plan.name, len(jobs),
             len(plan.object_names), len(plan.seeds), min(plan.workers, len(jobs)), out)
    t = time.perf_counter()
    done = []
    if plan.workers > 1 and len(jobs) > 1:
        ctx = multiprocessing.get_context("spawn")  # a clean interpreter per worker (MuJoCo / GL / threads)
        with cf.ProcessPoolExecutor(min(plan.workers, len(jobs)), mp_context=ctx, initializer=_worker_init,
                                    initargs=(logging.getLogger().level,)) as pool:
            futures = {pool.submit(evaluate_recording, j): j for j in jobs}
            for fut in cf.as_completed(futures):
                done.append(_progress(fut.result(), len(done) + 1, len(jobs), t))
    else:
        for j in jobs:
            done.append(_progress(evaluate_recording(j), len(done) + 1, len(jobs), t))
    order = {(j["object"], j["seed"]): i for i, j in enumerate(jobs)}
    done.sort(key=lambda r: order[(r["object"], r["seed"])])
    for r in done:
        for k in ("segmentation", "geometry", "grasping"):
            results[k].extend(r.pop(k, []))
        results["recordings"].append(r)
    results["stage_wall_s"]["recordings (scan + replays + grasping)"] = time.perf_counter() - t

    work = out / WORK_DIR
    work.mkdir(exist_ok=True)
    _checkpoint(results, out)
    if plan.profile.enabled:
        from roboseg_app.eval.profile import run_profile

        log.info("runtime profile (%s, seed %d)", plan.profile.object, plan.profile.seed)
        results["profile"] = _stage(results, "runtime profile", run_profile, plan, load_config(**prof_args),
                                    rec_root / PROFILE_RECORDINGS, work, config_args=prof_args,
                                    reuse_scans=reuse_scans)
        _checkpoint(results, out)
    trial_plan = plan.trial_plan()
    if trial_plan is not None:
        from roboseg_app.eval.trials import run_trials

        log.info("trial series: %d conditions, %d trials", len(trial_plan.conditions),
                 sum(c.repeats for c in trial_plan.conditions))
        results["trials"] = _stage(results, "trials", run_trials, trial_plan, out / TRIALS_DIR,
                                   list(config_files), trial_over, verbose)
        results["trials_dir_rel"] = TRIALS_DIR
    results["machine"]["load_after"] = _load()
    results["wall_s"] = time.perf_counter() - t_start
    results["report"] = {k: str(v) for k, v in write_report(results, out).items()}
    (out / PARTIAL_JSON).unlink(missing_ok=True)
    return results


def _stage(results: dict, name: str, fn, *args, **kwargs):
    """Run one stage; a failure is recorded (``stage_errors``) and the other stages and the report go on."""
    import traceback

    t = time.perf_counter()
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the report of everything else is still written
        log.exception("evaluation stage %r failed", name)
        results.setdefault("stage_errors", {})[name] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        return None
    finally:
        results["stage_wall_s"][name] = time.perf_counter() - t


def _checkpoint(results: dict, out: Path) -> None:
    """The raw results so far (``eval.partial.json``): a crash later loses no measurement."""
    import json

    from roboseg.jsonutil import json_default
    from roboseg_app.eval.report import _clean

    (out / PARTIAL_JSON).write_text(json.dumps(_clean(results), default=json_default))


def _progress(r: dict, k: int, n: int, t0: float) -> dict:
    if r.get("error"):
        log.error("[%d/%d] %s seed %d FAILED: %s", k, n, r["object"], r["seed"], r["error"])
    else:
        ref = r.get("reference", {})
        scan = "reused scan" if r["scan"].get("reused") else f"scanned in {r['scan']['scan_wall_s']:.0f} s"
        log.info("[%d/%d] %s seed %d: %s, mIoU %.3f, F1@5mm %.3f (%.0f s; %.0f s elapsed)", k, n, r["object"],
                 r["seed"], scan, ref.get("miou", float("nan")), ref.get("f1_5mm", float("nan")), r["wall_s"],
                 time.perf_counter() - t0)
    return r


def rewrite_report(out: str | Path) -> dict:
    """Redraw report.md / report.html / plots from an existing ``eval.json`` (no measurement)."""
    import json

    from roboseg.errors import ConfigError
    from roboseg_app.eval.report import EVAL_JSON, write_report

    out = Path(out)
    p = out / EVAL_JSON
    if not p.exists():
        raise ConfigError(f"{out}: no {EVAL_JSON} (is this the --out folder of `roboseg eval`?)")
    results = json.loads(p.read_text())
    results["report"] = {k: str(v) for k, v in write_report(results, out).items()}
    return results
