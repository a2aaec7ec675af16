"""The evaluation report: ``eval.json`` (every raw row and summary), ``report.md`` (the tables in Markdown) and
``report.html`` (the same tables with the plots, PNG files next to it). Everything is drawn from one results dict,
the one the run that writes the report produced (``--report-only`` redraws it from ``eval.json``).
"""

from __future__ import annotations

import html
import json
import logging
import math
from pathlib import Path

import numpy as np

from roboseg.jsonutil import json_default
from roboseg_app.eval import aggregate, plots
from roboseg_app.eval.tables import DASH, Table, fmt, pm

log = logging.getLogger(__name__)

EVAL_JSON = "eval.json"
REPORT_MD = "report.md"
REPORT_HTML = "report.html"
NARROW_FIGURES = ("trials_chart",)  # tall pictures drawn smaller

STAND_INS = """\
Everything in this report ran in the MuJoCo digital twin with simulated stand-ins where the SPEC names them. What
the numbers mean:

* **They measure the pipeline (real code on simulated input):** TSDF fusion and its crop, the odometry and its
  gating, keyframe selection, the voxel voting (instance association, top-K table, label rule), map export and the
  5 mm metrics, the antipodal grasp proposer, part assignment of candidates, task resolution (offline resolver),
  IK, collision checking, Ruckig timing and the behaviour tree of the trials. Their per-call costs in the runtime
  profile are the costs of this code on this CPU, and relative results (K=3 vs K=1 voting, fused map vs single
  view, kinematic vs odometry vs fused poses, selection vs unfiltered top-1) show what each mechanism buys
  *against errors of the simulated kind*.
* **They would change with a real segmenter:** every part IoU. The masks are ground truth passed through a noise
  model (boundary jitter, misses, splits, confusions, spurious blobs, shifts); SAM3 makes other, correlated errors
  (a whole view wrong, a part never recognised, textures mistaken for parts), so absolute mIoU, the gain of voting
  and the noise sweep describe the model of errors, not SAM3. The simulated segmenter runs in milliseconds; SAM3
  takes hundreds of milliseconds per keyframe on a GPU and seconds on a CPU, so with it the keyframe queue drops
  keyframes and the semantic latency in the profile grows — the geometry stream is built not to wait for it.
* **They would change with a real sensor and robot:** geometry accuracy/completeness depend on the depth-noise
  model (stereo noise growing with depth squared, quantisation, edge and grazing dropouts); a real D435i adds
  multipath, IR-pattern holes, flying pixels and temporal noise. The kinematic error here is encoder noise plus a
  fixed hand-eye error with images and joint readings exactly synchronous; a real arm adds joint offsets,
  deflection and camera-to-robot latency. Odometry works on the twin's rendering (simple materials, no motion blur,
  no auto-exposure). The render time is the twin's cost (a real camera delivers frames), not the pipeline's.
* **Trials:** physical success comes from the twin's contact physics and part success from the finger contacts
  against the ground-truth part geometry; on the real cell part success is the operator's judgement.
"""


GRASP_TEXT = """\
On the map of each recording (kinematic poses, K=3, default segmenter noise) the task sentence is resolved to part
names by the offline resolver, the antipodal proposer's candidates are assigned the part between their fingers, and
the best target candidate with a collision-free grasp motion from home is selected, as in a run (no execution here:
the trials execute). Whether a candidate *truly* lies on the target part is decided by the same assignment rule on
the ground-truth surface; the unfiltered top-1 is the proposer's best-scored candidate whatever its part.
"""


def _clean(o):
    """NaN / inf -> None (strict JSON)."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.generic):
        return _clean(o.item())
    return o


def build(results: dict, out: Path) -> dict:
    """Tables, summaries and plots of ``results``; returns {"sections": [...], "summary": {...}, "figures": {...}}."""
    from roboseg_app.eval.plan import EvalPlan

    plan = EvalPlan.model_validate(results["plan"])
    sections, summary, figures = [], {}, {}
    seg_rows, geo_rows, grasp_rows = results["segmentation"], results["geometry"], results["grasping"]

    def fig(name, fn, *a):
        try:
            figures[name] = fn(*a, out / f"{name}.png")
        except Exception:  # noqa: BLE001 - a broken plot must not lose the tables
            log.exception("plot %s failed", name)

    if seg_rows:
        tabs, s = aggregate.segmentation(seg_rows, plan)
        summary["segmentation"] = s
        fig("segmentation_sweep", plots.segmentation_sweep, s, plan.segmentation.top_k)
        fig("segmentation_objects", plots.segmentation_objects, seg_rows, plan.segmentation.top_k, s["default_level"])
        sections.append(("segmentation", "1. Part segmentation", _seg_text(s, plan), tabs,
                         ["segmentation_objects", "segmentation_sweep"]))
    if geo_rows:
        tabs, s = aggregate.geometry(geo_rows, plan)
        summary["geometry"] = s
        fig("geometry", plots.geometry, s)
        sections.append(("geometry", "2. Geometry by pose source", _geo_text(geo_rows), tabs, ["geometry"]))
    if grasp_rows:
        tabs, s = aggregate.grasping(grasp_rows)
        summary["grasping"] = s
        sections.append(("grasping", "3. Grasp indexing", GRASP_TEXT, tabs, []))
    tr = results.get("trials")
    if tr:
        tabs, s = aggregate.trials(tr)
        summary["trials"] = s
        if tr.get("summary_png"):
            figures["trials_chart"] = str(Path(results["trials_dir_rel"]) / tr["summary_png"])
        sections.append(("trials", "4. Trials", _trials_text(tr, results), tabs,
                         ["trials_chart"] if "trials_chart" in figures else []))
    prof = results.get("profile")
    if prof:
        tabs, s = aggregate.profile(prof, tr, grasp_rows)
        summary["profile"] = s
        fig("profile_components", plots.profile_components, s["components"])
        fig("profile_growth", plots.profile_growth, prof)
        sections.append(("profile", "5. Runtime profile", _profile_text(prof), tabs,
                         ["profile_components", "profile_growth"]))
    sections.append(("stand_ins", "6. What the simulated stand-ins mean", STAND_INS, [], []))
    return {"sections": sections, "summary": summary, "figures": figures, "plan": plan}


def headline(summary: dict, results: dict) -> Table:
    t = Table("Headline numbers of this run", ["quantity", "value"], key="headline")
    s = summary.get("segmentation")
    if s:
        d = s["by_level"].get(s["default_level"], {})
        for key, label in (("miou_k3", "map mIoU, K=3, default noise"), ("miou_k1", "map mIoU, K=1, default noise"),
                           ("coverage_miou_k3", "coverage mIoU, K=3"), ("mask_miou", "single-view mask mIoU")):
            if key in d:
                t.add(label + " (mean ± std over objects)", pm(d[key]))
    g = summary.get("geometry")
    if g:
        for k, v in g.items():
            if k.startswith(f"{_recorded_key(results)}/"):
                t.add(f"Chamfer / F1@5mm, {k.rsplit('/', 1)[1]} poses, recorded hand-eye error",
                      f"{pm(v['chamfer_mm'], 2)} mm / {pm(v['f1_5mm'])}")
    gr = summary.get("grasping")
    if gr:
        t.add("conditions with target-part candidates", aggregate._rate(gr["target_candidates_exist"]))
        t.add("grasp selection on the target part (true part)", aggregate._rate(gr["selection_on_target"]))
        t.add("unfiltered top-1 candidate on the target part", aggregate._rate(gr["top1_on_target"]))
        t.add("candidate coverage (assigned a known part)", fmt(gr["coverage_overall"]))
    tr = summary.get("trials")
    if tr and tr.get("trials"):
        t.add("trials: physical / part / both success",
              f"{fmt(tr['physical'])} / {fmt(tr['part'])} / {fmt(tr['both'])} of {tr['trials']}")
    p = summary.get("profile")
    if p:
        t.add("live geometry FPS (frames dropped)", ", ".join(
            f"{k} {fmt(v, 1)} ({p['frames_dropped'][k]})" for k, v in p["geometry_fps"].items()))
        t.add("scan end -> grasp selected [s]", fmt(p["scan_to_grasp_s"], 2))
        t.add("peak memory of a live replay [MiB]", fmt(p["peak_memory_mib"], 0))
    t.add("wall time of this evaluation [s]", fmt(results.get("wall_s"), 0))
    return t


def _recorded_key(results: dict) -> str:
    rows = [r for r in results["geometry"] if r["hand_eye_poses"] == "recorded"]
    return f"{rows[0]['hand_eye_mm']:g}mm/{rows[0]['hand_eye_deg']:g}deg" if rows else "?"


def _seg_text(s: dict, plan) -> str:
    ks = plan.segmentation.top_k
    txt = (f"Each scan was recorded once and its keyframes re-voted for every voting rule and noise level "
           f"({', '.join('x' + format(x, 'g') for x in plan.segmentation.noise_levels)} the default noise; "
           f"K = {', '.join(map(str, ks))}) on the same TSDF surface with the same keyframe poses; at one noise level "
           f"every K sees the very same masks.")
    if "voting_gain_default" in s and np.isfinite(s["voting_gain_default"]):
        txt += (f" At the default noise, K={ks[-1]} voting changes the map mIoU by {s['voting_gain_default']:+.3f} "
                f"over K={ks[0]}, and the fused map differs from the single-view masks by "
                f"{s['fusion_gain_default']:+.3f} (3-D points vs 2-D pixels: comparable in kind, not identical).")
    return txt


def _geo_text(rows: list[dict]) -> str:
    checks = [r["rederivation_check"] for r in rows if r.get("rederivation_check")]
    txt = ("Larger hand-eye errors were not scanned again: each recording's kinematic poses were re-derived as "
           "FK(measured joint readings) x true camera mount x a larger calibration error (the twin's error direction "
           "for that seed, scaled). The images do not depend on the calibration error (the simulated camera sits at "
           "the true mount), so this is the scan a robot with that error would have recorded, except that its "
           "viewpoints were planned with the recorded calibration (a few millimetres apart).")
    if checks:
        dt = max(c["check_max_translation_m"] for c in checks)
        dr = max(c["check_max_rotation_rad"] for c in checks)
        txt += (f" Check: the same formula with the recorded error reproduces every recorded kinematic pose to "
                f"{dt * 1e3:.2g} mm / {math.degrees(dr):.2g}°.")
    return txt


def _trials_text(tr: dict, results: dict) -> str:
    return (f"The trial series was run by the trial runner of `roboseg trials` (unattended: the twin resets itself "
            f"with a new seeded placement per trial) into `{results.get('trials_dir_rel', 'trials')}/`, with the "
            f"config overrides {', '.join(results.get('trials_overrides') or []) or 'none'}; exit code "
            f"{tr.get('exit_code')}.")


def _profile_text(p: dict) -> str:
    return (f"Measured on a dedicated scan of the {p['object']} (seed {p['seed']}, {p['resolution'][0]}x"
            f"{p['resolution'][1]}, first {p['frames']} frames), after the other experiments, so only the "
            f"machine's other users compete. The resolution curve resamples the same frames (colour area-averaged, "
            f"depth and labels nearest); render times come from twin renders at each resolution. Every replay ran "
            f"in a fresh process, so its peak memory is its own.")


def _run_details(results: dict) -> Table:
    t = Table("How this run was made", ["item", "value"], key="run")
    plan = results["plan"]
    t.add("plan", f"{plan['name']}: {plan.get('description', '')}")
    t.add("plan file", str(results.get("plan_file")))
    t.add("objects x seeds", f"{len(results['recordings'])} recordings "
                             f"({', '.join(sorted({r['object'] for r in results['recordings']}))}; seeds "
                             f"{', '.join(map(str, plan['seeds']))})")
    t.add("config overrides of the library scans", ", ".join(results.get("overrides") or []) or "none")
    t.add("config overrides of the profile", ", ".join(results.get("profile_overrides") or []) or "none")
    res = {tuple(r["scan"]["resolution"]) for r in results["recordings"] if r.get("scan", {}).get("resolution")}
    t.add("scan resolution", ", ".join(f"{w}x{h}" for w, h in sorted(res)) or DASH)
    reused = sum(bool(r.get("scan", {}).get("reused")) for r in results["recordings"])
    t.add("recordings reused from an earlier run", f"{reused}/{len(results['recordings'])}")
    t.add("segmenter", "SIMULATED stand-in (ground-truth labels through a noise model)")
    for k, v in (results.get("stage_wall_s") or {}).items():
        t.add(f"wall time: {k} [s]", fmt(v, 1))
    m = results.get("machine") or {}
    t.add("machine", f"{m.get('cpus', '?')} CPUs, load average {fmt(m.get('load_before'), 1)} before / "
                     f"{fmt(m.get('load_after'), 1)} after, {m.get('date', '')}")
    t.add("git commit", results.get("git_commit") or DASH)
    errs = [f"{r['object']} s{r['seed']}: {r['error']}" for r in results["recordings"] if r.get("error")]
    t.add("failed recordings", "; ".join(errs) or "none")
    stage_errs = [f"{k}: {v.splitlines()[0]}" for k, v in (results.get("stage_errors") or {}).items()]
    t.add("failed stages", "; ".join(stage_errs) or "none")
    return t


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px auto;max-width:1250px;color:#222;
line-height:1.45;padding:0 16px}
h1{font-size:24px;margin-bottom:4px} h2{font-size:19px;margin-top:34px;border-bottom:1px solid #ddd;padding-bottom:4px}
.sub{color:#666;margin-top:0} .table{margin:14px 0 18px 0;overflow-x:auto} .caption{font-weight:600;margin:6px 0}
table{border-collapse:collapse;font-size:12.5px} th,td{border:1px solid #d6d6d6;padding:3px 7px;text-align:left}
th{background:#f3f4f6} tr:nth-child(even) td{background:#fafafa} .note{font-size:12px;color:#555;margin:4px 0}
img{max-width:100%;border:1px solid #eee;margin:6px 0} img.narrow{max-width:760px} .sim{background:#fff4d6;border:1px solid #f0d27a;
padding:6px 10px;border-radius:4px;font-size:13px} .text{max-width:1000px} nav a{margin-right:12px}
"""


def _md_text(text: str) -> str:
    """The little Markdown the section texts use (paragraphs, '* ' bullets, **bold**, `code`) as HTML."""
    import re

    def inline(s: str) -> str:
        s = html.escape(s)
        s = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", s)
        s = re.sub(r"\*(.+?)\*", r"<i>\1</i>", s)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", s)

    out, items, para = [], [], []
    for line in text.splitlines() + [""]:
        if line.startswith("* "):
            if para:
                out.append(f"<p>{inline(' '.join(para))}</p>")
                para = []
            items.append(line[2:])
        elif line.startswith("  ") and items:
            items[-1] += " " + line.strip()
        elif not line.strip():
            if items:
                out.append("<ul>" + "".join(f"<li>{inline(i)}</li>" for i in items) + "</ul>")
                items = []
            if para:
                out.append(f"<p>{inline(' '.join(para))}</p>")
                para = []
        else:
            para.append(line.strip())
    return "\n".join(out)


def write_report(results: dict, out: Path) -> dict[str, Path]:
    """Write eval.json, report.md and report.html (+ PNGs) into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    b = build(results, out)
    head = headline(b["summary"], results)
    run = _run_details(results)
    results["summary"] = b["summary"]
    tables = {t.key: t.to_dict() for _k, _title, _txt, tabs, _f in b["sections"] for t in tabs}
    tables[head.key], tables[run.key] = head.to_dict(), run.to_dict()
    results["tables"] = tables
    json_path = out / EVAL_JSON
    json_path.write_text(json.dumps(_clean(results), indent=1, default=json_default))
    plan = b["plan"]
    title = f"RoboSeg evaluation: plan '{plan.name}'"
    sim_note = ("All results come from the MuJoCo digital twin with a SIMULATED segmenter and simulated sensor: see "
                "section 6 for which numbers measure the pipeline and which would change with real hardware.")
    md = [f"# {title}", "", plan.description, "", f"> {sim_note}", "", head.to_markdown()]
    body = [f"<h1>{html.escape(title)}</h1><p class='sub'>{html.escape(plan.description)}</p>",
            f"<p class='sim'>{html.escape(sim_note)}</p>",
            "<nav>" + "".join(f"<a href='#{k}'>{html.escape(t)}</a>" for k, t, *_ in b["sections"]) + "</nav>",
            head.to_html()]
    for key, sec_title, text, tabs, figs in b["sections"]:
        md += [f"## {sec_title}", "", text, ""] + [t.to_markdown() for t in tabs]
        md += [f"![{f}]({b['figures'][f]})" for f in figs if f in b["figures"]] + [""]
        body.append(f"<h2 id='{key}'>{html.escape(sec_title)}</h2><div class='text'>{_md_text(text)}</div>")
        for f in figs:
            if f in b["figures"]:
                cls = " class='narrow'" if f in NARROW_FIGURES else ""
                body.append(f"<img{cls} src='{html.escape(b['figures'][f])}' alt='{html.escape(f)}'>")
        body += [t.to_html() for t in tabs]
    md += ["## Run details", "", run.to_markdown()]
    body += ["<h2 id='run'>Run details</h2>", run.to_html()]
    (out / REPORT_MD).write_text("\n".join(md))
    (out / REPORT_HTML).write_text(f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
                                   f"</title><style>{CSS}</style></head><body>{''.join(body)}</body></html>")
    log.info("report: %s", out / REPORT_HTML)
    return {"json": json_path, "markdown": out / REPORT_MD, "html": out / REPORT_HTML}
