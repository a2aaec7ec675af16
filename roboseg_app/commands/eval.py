"""``roboseg eval [PLAN] [--out DIR] [--quick]``: the evaluation suite in the twin, written as one report.

Runs the experiments of an evaluation plan (``roboseg_app/eval_plans/default.yaml`` unless PLAN is given;
``--quick`` runs ``quick.yaml``, the CI plan) over the object library: part segmentation (K=1 vs K=3 voting over a
noise sweep, beside the segmenter's single-view mask IoU), geometry by pose source at the recorded and larger
hand-eye errors, grasp indexing per object/task condition, a trial series, and the per-component runtime profile.
Writes ``DIR/eval.json``, ``DIR/report.md`` and ``DIR/report.html`` with PNG plots next to it; the recorded scans
stay in ``DIR/recordings`` (or ``--recordings``), and ``--reuse-scans`` replays those made with the same scan
settings instead of scanning again.
``--report-only`` redraws the report of ``DIR`` from its ``eval.json``.
"""

from __future__ import annotations

import logging
from pathlib import Path

from roboseg.errors import ConfigError

log = logging.getLogger("roboseg.eval")

DEFAULT_OUT_ROOT = Path("out/eval")


def _plan_path(args) -> Path:
    from roboseg_app.eval.plan import DEFAULT_PLAN, PLAN_DIR, QUICK_PLAN

    if args.quick and args.plan:
        raise ConfigError(f"--quick runs the shipped quick plan; drop it or the plan {args.plan!r}")
    if args.quick:
        return QUICK_PLAN
    if not args.plan:
        return DEFAULT_PLAN
    p = Path(args.plan)
    if not p.exists() and (PLAN_DIR / f"{args.plan}.yaml").exists():  # a shipped plan by name
        return PLAN_DIR / f"{args.plan}.yaml"
    return p


def _handler(args) -> int:
    import os

    from roboseg_app.eval.runner import rewrite_report, run_eval

    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering in this process and its workers
    if args.report_only:
        if not args.out:
            raise ConfigError("--report-only needs --out DIR (the folder holding eval.json)")
        res = rewrite_report(args.out)
    else:
        plan = _plan_path(args)
        out = Path(args.out) if args.out else DEFAULT_OUT_ROOT / plan.stem
        res = run_eval(plan, out, profile=getattr(args, "profile", None) or "sim", config_files=args.config,
                       overrides=args.overrides, recordings=args.recordings, reuse_scans=args.reuse_scans,
                       verbose=args.verbose)
    rep = res["report"]
    failed = [f"{r['object']} s{r['seed']}" for r in res["recordings"] if r.get("error")]
    failed += [f"stage {k}" for k in res.get("stage_errors") or {}]
    print(f"evaluation {res['plan']['name']!r}: {len(res['recordings'])} recordings in {res.get('wall_s', 0):.0f} s"
          f"{'; FAILED: ' + ', '.join(failed) if failed else ''}")
    print(f"  report: {rep['html']}\n  tables: {rep['markdown']}\n  data:   {rep['json']}")
    return 1 if failed else 0


def register(sub) -> None:
    p = sub.add_parser("eval", help="the evaluation suite in the twin (segmentation, geometry, grasp indexing, "
                                    "trials, runtime profile) as one report", description=__doc__.split("\n\n")[0])
    p.add_argument("plan", nargs="?", metavar="PLAN", help="evaluation plan YAML, or the name of a shipped plan "
                                                           "(default, quick); default: default")
    p.add_argument("--out", metavar="DIR", help="output folder (default: out/eval/<plan name>)")
    p.add_argument("--quick", action="store_true", help="the small CI plan (one object, tiny renders, < 3 min)")
    p.add_argument("--recordings", metavar="DIR", help="folder of the recorded scans (default: DIR/recordings)")
    p.add_argument("--reuse-scans", action="store_true", help="replay recordings made earlier with the same scan "
                                                              "settings instead of scanning again")
    p.add_argument("--report-only", action="store_true", help="redraw the report of --out DIR from its eval.json")
    p.set_defaults(handler=_handler)
