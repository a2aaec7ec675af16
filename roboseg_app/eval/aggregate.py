"""From the raw rows of one evaluation run to its summary numbers and tables (nothing here measures anything).

Aggregation rule everywhere: a quantity is first averaged over the seeds of an object, then mean +- std is taken
over objects (so an object scanned with more seeds does not weigh more).
"""

from __future__ import annotations

from collections import Counter, defaultdict

import numpy as np

from roboseg_app.eval.stats import mean_std
from roboseg_app.eval.tables import DASH, Table, fmt, pm


def _per_object_mean(rows: list[dict], key) -> dict[str, float]:
    acc: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        v = key(r) if callable(key) else r.get(key)
        if v is not None and np.isfinite(v):
            acc[r["object"]].append(float(v))
    return {o: float(np.mean(v)) for o, v in acc.items()}


def over_objects(rows: list[dict], key) -> dict:
    """mean +- std over objects of the per-object (seed-averaged) value of ``key``."""
    return mean_std(list(_per_object_mean(rows, key).values()))


def default_level(levels: list[float]) -> float:
    """The noise level closest to the default (1)."""
    return min(levels, key=lambda x: (abs(x - 1.0), x)) if levels else 1.0


# --- 1. segmentation ----------------------------------------------------------------------------------------------
def segmentation(rows: list[dict], plan) -> tuple[list[Table], dict]:
    levels = plan.segmentation.noise_levels
    ks = plan.segmentation.top_k
    d = default_level(levels)
    at_d = [r for r in rows if r["noise_level"] == d]
    objects = list(dict.fromkeys(r["object"] for r in rows))
    t1 = Table(f"Part segmentation per object at the default segmenter noise (x{d:g}): fused-map mIoU with K=1 "
               f"(last label wins) vs K=3 voting, coverage-aware mIoU, and the segmenter's own single-view mask "
               f"mIoU", ["object", "seeds"] + [f"mIoU K={k}" for k in ks] + [f"coverage mIoU K={k}" for k in ks]
               + ["single-view mask mIoU"], key="seg_objects",
               note="mIoU: predicted points within 5 mm of the ground-truth surface, each labelled by its nearest GT "
                    "point; coverage mIoU: over the GT surface sample, unreconstructed GT points count as misses. "
                    "Mask mIoU: 2-D IoU of the masks against the GT label image, pooled over the keyframes the "
                    "map voted with. Values: mean over seeds.")
    for o in objects:
        ro = [r for r in at_d if r["object"] == o]
        cells = [o, str(len({r["seed"] for r in ro}))]
        cells += [fmt(_mean([r["miou"] for r in ro if r["top_k"] == k])) for k in ks]
        cells += [fmt(_mean([r["coverage_miou"] for r in ro if r["top_k"] == k])) for k in ks]
        cells.append(fmt(_mean([r["mask_miou"] for r in ro if r["top_k"] == ks[0]])))
        t1.add(*cells)
    summ = {"default_level": d, "by_level": {}}
    for lv in levels:
        rl = [r for r in rows if r["noise_level"] == lv]
        summ["by_level"][lv] = {
            **{f"miou_k{k}": over_objects([r for r in rl if r["top_k"] == k], "miou") for k in ks},
            **{f"coverage_miou_k{k}": over_objects([r for r in rl if r["top_k"] == k], "coverage_miou") for k in ks},
            "mask_miou": over_objects([r for r in rl if r["top_k"] == ks[0]], "mask_miou")}
    sd = summ["by_level"].get(d, {})
    t1.add(*(["**mean ± std over objects**", ""] + [pm(sd.get(f"miou_k{k}")) for k in ks]
             + [pm(sd.get(f"coverage_miou_k{k}")) for k in ks] + [pm(sd.get("mask_miou"))]))

    t2 = Table(f"Part IoU per part at the default noise (x{d:g})", ["object", "part"]
               + [f"IoU K={k}" for k in ks] + [f"coverage IoU K={ks[-1]}", "single-view mask IoU"], key="seg_parts")
    for o in objects:
        ro = [r for r in at_d if r["object"] == o]
        parts = list(dict.fromkeys(p for r in ro for p in r["iou_per_part"]))
        for p in parts:
            cells = [o, p] + [fmt(_mean([r["iou_per_part"].get(p) for r in ro if r["top_k"] == k])) for k in ks]
            cells.append(fmt(_mean([r["coverage_iou_per_part"].get(p) for r in ro if r["top_k"] == ks[-1]])))
            cells.append(fmt(_mean([r["mask_iou_per_part"].get(p) for r in ro if r["top_k"] == ks[0]])))
            t2.add(*cells)

    t3 = Table("Noise sweep: how gracefully voting degrades (mean ± std over objects)", ["noise level"]
               + [f"mIoU K={k}" for k in ks] + [f"coverage mIoU K={k}" for k in ks] + ["single-view mask mIoU"],
               key="seg_sweep", note="Noise level: multiple of every default failure rate and pixel magnitude of "
                                     "the simulated segmenter (0 = exact ground-truth masks).")
    for lv in levels:
        s = summ["by_level"][lv]
        t3.add(*([f"x{lv:g}"] + [pm(s[f"miou_k{k}"]) for k in ks] + [pm(s[f"coverage_miou_k{k}"]) for k in ks]
                 + [pm(s["mask_miou"])]))
    if len(ks) > 1:
        lo, hi = ks[0], ks[-1]
        summ["voting_gain_default"] = _diff(sd.get(f"miou_k{hi}"), sd.get(f"miou_k{lo}"))
        summ["fusion_gain_default"] = _diff(sd.get(f"miou_k{hi}"), sd.get("mask_miou"))
    return [t1, t3, t2], summ


# --- 2. geometry --------------------------------------------------------------------------------------------------
GEO_COLS = (("accuracy_mm", "accuracy [mm]", 2), ("completeness_mm", "completeness [mm]", 2),
            ("chamfer_mm", "Chamfer [mm]", 2), ("f1_5mm", "F1@5mm", 3), ("f1_10mm", "F1@10mm", 3))


def _pose_err(r):
    return r["pose_error"].get("mean_translation_mm")


def geometry(rows: list[dict], plan) -> tuple[list[Table], dict]:
    levels = list(dict.fromkeys((r["hand_eye_mm"], r["hand_eye_deg"], r["hand_eye_poses"]) for r in rows))
    srcs = list(dict.fromkeys(r["pose_source"] for r in rows))
    t1 = Table("Geometry of the instance cloud by pose source (mean ± std over objects)",
               ["hand-eye error", "poses", "pose source"] + [c[1] for c in GEO_COLS]
               + ["mIoU", "camera pose error [mm]", "odometry accepted / rejected / failed"], key="geo_summary",
               note="Accuracy: mean distance reconstruction -> GT surface; completeness: GT -> reconstruction; "
                    "Chamfer: their sum; F1 at 5 / 10 mm. Camera pose error: mean translation error of the poses "
                    "the geometry stream fused, against the twin's true camera poses. 'recorded': the scans' own "
                    "kinematic poses; 're-derived': FK(measured joints) x true mount x a larger calibration error "
                    "(same images, see the notes below).")
    summ: dict = {}
    for t_mm, r_deg, how in levels:
        for src in srcs:
            rs = [r for r in rows if (r["hand_eye_mm"], r["hand_eye_deg"], r["hand_eye_poses"]) == (t_mm, r_deg, how)
                  and r["pose_source"] == src]
            if not rs:
                continue
            s = {k: over_objects(rs, k) for k, _, _ in GEO_COLS}
            s["miou"] = over_objects(rs, "miou")
            s["pose_error_mm"] = over_objects(rs, _pose_err)
            od = [sum(r["odometry"][k] for r in rs) for k in ("accepted", "rejected", "failed")]
            summ[f"{t_mm:g}mm/{r_deg:g}deg/{src}"] = s
            t1.add(f"{t_mm:g} mm / {r_deg:g}°", how, src, *[pm(s[k], dg) for k, _, dg in GEO_COLS], pm(s["miou"]),
                   pm(s["pose_error_mm"], 2), " / ".join(str(v) for v in od) if src != "kinematic" else DASH)
    cols = ["object", "pose source"]
    for t_mm, r_deg, _how in levels:
        e = f"{t_mm:g} mm / {r_deg:g}°"
        cols += [f"accuracy [mm] @{e}", f"completeness [mm] @{e}", f"F1@5mm @{e}", f"pose error [mm] @{e}"]
    t2 = Table("Geometry per object and hand-eye error (mean over seeds)", cols, key="geo_objects")
    for o in dict.fromkeys(r["object"] for r in rows):
        for src in srcs:
            cells = [o, src]
            for lv in levels:
                rs = [r for r in rows if r["object"] == o and r["pose_source"] == src
                      and (r["hand_eye_mm"], r["hand_eye_deg"], r["hand_eye_poses"]) == lv]
                cells += [fmt(_mean([r["accuracy_mm"] for r in rs]), 2),
                          fmt(_mean([r["completeness_mm"] for r in rs]), 2), fmt(_mean([r["f1_5mm"] for r in rs])),
                          fmt(_mean([_pose_err(r) for r in rs]), 2)]
            t2.add(*cells)
    return [t1, t2], summ


# --- 3. grasp indexing --------------------------------------------------------------------------------------------
def grasping(rows: list[dict]) -> tuple[list[Table], dict]:
    crashed = [r for r in rows if r.get("error")]  # a stage crashed: it counts as a failed selection
    t1 = Table("Grasp indexing per object/task condition and seed",
               ["object", "seed", "task", "target", "resolved to", "candidates", "coverage", "target candidates",
                "target candidates exist?", "selected (map label / true part)", "selection on target?",
                "unfiltered top-1 true part", "top-1 on target?", "failure"], key="grasp_conditions",
               note="True parts: the candidate's closing region assigned on the ground-truth surface with the same "
                    "rule as on the map. Selection: best target candidate with a collision-free IK + grasp motion "
                    "from home (at most run.max_plan_attempts tried).")
    for r in rows:
        sel = f"{r['selected_map_part']} / {r['selected_gt_part']}" if r["selected"] else DASH
        t1.add(r["object"], str(r["seed"]), r["task"], r["target"], fmt(r["resolution"]["parts"]),
               str(r["candidates"]), fmt(r["coverage"]), str(r["target_candidates"]), r["target_candidates_exist"],
               sel, r["selection_on_target"], fmt(r["top1_gt_part"]), r["top1_on_target"],
               _short(r["failure"]) if r["failure"] else DASH)
    n = len(rows)
    cands = sum(r["candidates"] for r in rows)
    labelled = sum(round(r["coverage"] * r["candidates"]) for r in rows)
    prec = [r["label_precision"] for r in rows if r["label_precision"] is not None]
    summ = {"conditions": n, "crashed": len(crashed),
            "target_candidates_exist": _share(r["target_candidates_exist"] for r in rows),
            "selection_on_target": _share(r["selection_on_target"] for r in rows),
            "top1_on_target": _share(r["top1_on_target"] for r in rows),
            "resolved_to_target": _share(r["resolved_to_target"] for r in rows),
            "coverage_overall": labelled / cands if cands else float("nan"),
            "candidates": cands, "label_precision_mean": float(np.mean(prec)) if prec else float("nan")}
    t2 = Table("Grasp indexing overall", ["conditions (of them crashed)", "task resolved to the target part",
                                          "target-part candidates exist", "selection on the target part (true)",
                                          "unfiltered top-1 on the target part (true)",
                                          "coverage (candidates assigned a known part)",
                                          "label precision (map part = true part)"], key="grasp_overall")
    if crashed:
        t2.note = (f"{len(crashed)} condition(s) crashed in a library stage (the failure column names the exception; "
                   f"the traceback is in eval.json); they count as failed selections.")
    t2.add(f"{n} ({len(crashed)})", _rate(summ["resolved_to_target"]), _rate(summ["target_candidates_exist"]),
           _rate(summ["selection_on_target"]), _rate(summ["top1_on_target"]),
           f"{fmt(summ['coverage_overall'])} ({labelled}/{cands})", fmt(summ["label_precision_mean"]))
    return [t2, t1], summ


# --- 4. trials ----------------------------------------------------------------------------------------------------
def trials(res: dict | None) -> tuple[list[Table], dict]:
    if not res:
        return [], {}
    t1 = Table("Trial series: physical success (lifted and held), part success (fingers on the requested part), both",
               ["#", "condition", "trials", "physical success", "part success", "both"], key="trials_table")
    tot = {"trials": 0, "physical": 0, "part": 0, "both": 0}
    for r in res["rows"]:
        n = r["trials"]
        t1.add(str(r["condition"]), r["label"], str(n) + (f" (+{r['skipped']} skipped)" if r["skipped"] else ""),
               *[_count(r[k], n) for k in ("physical", "part", "both")])
        for k in ("physical", "part", "both"):
            tot[k] += r[k]
        tot["trials"] += n
    t1.add("", "**all conditions**", str(tot["trials"]), *[_count(tot[k], tot["trials"]) for k in
                                                            ("physical", "part", "both")])
    t2 = Table("Failure reasons of the trials that did not succeed", ["failure reason", "trials"],
               key="trials_failures")
    reasons = Counter(_reason_head(r.get("failure_reason")) for r in res["trials"] if not r.get("success"))
    for reason, n in reasons.most_common():
        t2.add(reason, str(n))
    if not reasons:
        t2.add("(none: every trial succeeded)", "0")
    t3 = Table("Every trial", ["condition", "repeat", "seed", "status", "physical", "part", "selected part",
                               "attempts", "duration [s]", "failure reason"], key="trials_all")
    for r in res["trials"]:
        t3.add(str(r["condition"]), str(r["repeat"]), str(r["seed"]), r["status"], bool(r["physical_success"]),
               r["part_success"], fmt(r.get("selected_part")), str(r.get("attempts", 0)), fmt(r.get("duration_s"), 1),
               _reason_head(r.get("failure_reason")) if r.get("failure_reason") else DASH)
    summ = {k: (tot[k] / tot["trials"] if tot["trials"] else float("nan")) for k in ("physical", "part", "both")}
    summ["trials"] = tot["trials"]
    return [t1, t2, t3], summ


# --- 5. runtime profile -------------------------------------------------------------------------------------------
def _t(stat: dict | None) -> tuple[str, str, str]:
    if not stat or not stat.get("n"):
        return "0", DASH, DASH
    return str(stat["n"]), fmt(stat["median_ms"], 1), fmt(stat["p95_ms"], 1)


def profile(p: dict | None, trial_res: dict | None, grasp_rows: list[dict]) -> tuple[list[Table], dict]:
    from roboseg_app.eval.stats import timing

    if not p:
        return [], {}
    res = f"{p['resolution'][0]}x{p['resolution'][1]}"
    live = {r["pose_source"]: r for r in p["live"]}
    first = p["live"][0]
    odo = next((r for r in p["live"] if r["pose_source"] != "kinematic"), None)
    render = next((r for r in p["render"] if r["scale"] == 1.0), p["render"][-1])
    s2g = p.get("scan_to_grasp") or {}
    exe = timing((trial_res or {}).get("execution_s", []))
    comp = [
        ("render (colour + depth + labels)", render["render"], f"twin at {render['resolution'][0]}x"
                                                               f"{render['resolution'][1]}"),
        ("simulated camera read (render + depth noise + pose)", render["camera_read"], "twin"),
        ("odometry (pose estimate)", odo["odometry"] if odo else None,
         f"live replay, {odo['pose_source']} poses" if odo else "no odometry pose source replayed"),
        ("TSDF integration", first["integration"], f"live replay, {first['pose_source']}"),
        ("segmentation (simulated segmenter)", first["segmentation"], "live replay, per keyframe"),
        ("voting", first["voting"], "live replay, per keyframe"),
        ("export: map snapshot (extract + label)", timing([first.get("snapshot_s")]), "after the live replay"),
        ("export: map files", timing([s2g.get("stages_s", {}).get("export_files_s")]), "cloud.ply, instances.json"),
        ("grasp proposal", s2g.get("proposal"), "antipodal proposer on the live map"),
        ("part assignment", s2g.get("assignment"), "all candidates at once"),
        ("IK (TCP pose of a target candidate)", s2g.get("ik"), "from home, per candidate"),
        ("trajectory (Ruckig, home -> IK solution)", s2g.get("trajectory"), "per candidate"),
        ("grasp-motion planning (IK + collision + Ruckig)", s2g.get("grasp_plan"), "per candidate tried"),
        ("execution (grasp, lift, verify, place)", exe, "trial series, twin physics"),
    ]
    t1 = Table(f"Runtime per component and call ({res} profile scan of the {p['object']})",
               ["component", "calls", "median [ms]", "p95 [ms]", "measured on"], key="profile_components",
               note="Wall clock on a shared machine: contention from other processes inflates medians and "
                    "especially p95.")
    for name, stat, src in comp:
        t1.add(name, *_t(stat), src)
    t2 = Table(f"Live replay at {first['camera_fps']:g} FPS ({first['frames']} frames of {res})",
               ["pose source", "geometry FPS", "frames dropped", "keyframes done / selected", "keyframes dropped",
                "odometry accepted / rejected / failed", "frame latency median / p95 [ms]",
                "keyframe latency median / p95 [ms]", "peak memory [MiB]", "memory growth [MiB]", "TSDF [MiB]"],
               key="profile_live", note="Each replay ran in a fresh process: peak memory is that process's peak "
                                        "resident set (libraries and the decoded frames included), growth what the "
                                        "replay added above the resident set it started with; TSDF: the voxel "
                                        "blocks in use.")
    for r in p["live"]:
        fl, kl = r["frame_latency"], r["keyframe_latency"]
        t2.add(r["pose_source"], fmt(r["geometry_fps"], 1), f"{r['frames_dropped']}/{r['frames']}",
               f"{r['keyframes_done']}/{r['keyframes_selected']}", str(r["keyframes_dropped"]),
               " / ".join(str(v) for v in r["odometry_counts"].values()) if r["pose_source"] != "kinematic" else DASH,
               f"{fmt(fl.get('median_ms'), 0)} / {fmt(fl.get('p95_ms'), 0)}",
               f"{fmt(kl.get('median_ms'), 0)} / {fmt(kl.get('p95_ms'), 0)}", fmt(r["memory"]["peak_mib"], 0),
               fmt(r["memory"]["growth_mib"], 0), fmt(r["tsdf_used_mib"], 1))
    trial_s2g = (trial_res or {}).get("scan_to_grasp_s", [])
    t3 = Table("From the end of the scan to a selected grasp", ["stage", "time [s]"], key="profile_scan_to_grasp",
               note=f"Measured after the {s2g.get('pose_source', '?')} live replay for the task "
                    f"{s2g.get('task', '?')!r} (selected: {s2g.get('selected_part') or s2g.get('failure')})."
                    + (f" In the trial runs the same stages took median {np.median(trial_s2g):.2f} s "
                       f"(n = {len(trial_s2g)}, stage timings of the runs)." if trial_s2g else ""))
    for k, v in (s2g.get("stages_s") or {}).items():
        t3.add(k.removesuffix("_s").replace("_", " "), fmt(v, 3))
    t3.add("**total**", fmt(s2g.get("total_s"), 3))
    t4 = Table(f"Growth with the TSDF voxel size ({p['voxel_growth'][0]['frames'] if p['voxel_growth'] else 0} "
               f"frames, kinematic poses)", ["voxel [mm]", "integration median / p95 [ms]",
                                             "voting median / p95 [ms]", "snapshot [ms]", "map points",
                                             "TSDF blocks", "TSDF [MiB]", "proposal [ms]", "assignment [ms]",
                                             "peak memory [MiB]", "memory growth [MiB]"], key="profile_voxel")
    for r in p["voxel_growth"]:
        t4.add(fmt(r["voxel_size_m"] * 1e3, 1), _mp(r["integration"]), _mp(r["voting"]),
               fmt(r["snapshot_s"] * 1e3, 0), str(r["map_points"]), str(r["tsdf_blocks"]), fmt(r["tsdf_used_mib"], 1),
               fmt(r["proposal_s"] * 1e3, 0), fmt(r["assignment_s"] * 1e3, 0), fmt(r["memory"]["peak_mib"], 0),
               fmt(r["memory"]["growth_mib"], 0))
    t5 = Table("Growth with the image resolution (profile frames resampled; fused poses)",
               ["resolution", "render median [ms]", "camera read median [ms]", "odometry median / p95 [ms]",
                "integration median / p95 [ms]", "segmentation median [ms]", "voting median / p95 [ms]",
                "peak memory [MiB]", "memory growth [MiB]"], key="profile_resolution")
    for r in p["resolution_growth"]:
        t5.add(f"{r['resolution'][0]}x{r['resolution'][1]}", fmt(r["render"].get("median_ms"), 1),
               fmt(r["camera_read"].get("median_ms"), 1), _mp(r["odometry"]), _mp(r["integration"]),
               fmt(r["segmentation"].get("median_ms"), 1), _mp(r["voting"]), fmt(r["memory"]["peak_mib"], 0),
               fmt(r["memory"]["growth_mib"], 0))
    summ = {"components": [[name, stat] for name, stat, _src in comp],
            "geometry_fps": {k: v["geometry_fps"] for k, v in live.items()},
            "frames_dropped": {k: v["frames_dropped"] for k, v in live.items()},
            "scan_to_grasp_s": s2g.get("total_s"),
            "peak_memory_mib": max(r["memory"]["peak_mib"] for r in p["live"])}
    return [t1, t2, t3, t4, t5], summ


def _mp(stat: dict) -> str:
    if not stat or not stat.get("n"):
        return DASH
    return f"{fmt(stat['median_ms'], 1)} / {fmt(stat['p95_ms'], 1)}"


MAX_CELL_CHARS = 150


def _reason_head(reason: str | None) -> str:
    """A failure reason without an attached traceback, cut for a table cell."""
    head = (reason or "?").split(" --- ")[0].splitlines()[0]
    return _short(head)


def _short(text: str) -> str:
    """A long message cut for a table cell (eval.json keeps it whole)."""
    return text if len(text) <= MAX_CELL_CHARS else text[:MAX_CELL_CHARS - 1] + "…"


def _mean(values) -> float:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def _diff(a: dict | None, b: dict | None) -> float:
    if not a or not b or not a.get("n") or not b.get("n"):
        return float("nan")
    return a["mean"] - b["mean"]


def _share(flags) -> dict:
    f = [bool(x) for x in flags]
    return {"k": sum(f), "n": len(f), "rate": (sum(f) / len(f)) if f else float("nan")}


def _rate(s: dict) -> str:
    return f"{s['k']}/{s['n']} ({fmt(s['rate'] * 100 if s['n'] else float('nan'), 0)} %)"


def _count(k: int, n: int) -> str:
    return f"{k}/{n} ({fmt(100 * k / n if n else float('nan'), 0)} %)"
