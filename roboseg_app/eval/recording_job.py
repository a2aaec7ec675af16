"""Everything measured on one (object, seed) recording: scan it once, then replay it for every mapper variant and
run the grasp conditions of that object. Runs in a worker process (arguments and result are plain data).
"""

from __future__ import annotations

import gc
import logging
import time
import traceback
from pathlib import Path

log = logging.getLogger(__name__)


def evaluate_recording(job: dict) -> dict:
    """job: ``object``, ``seed``, ``recordings`` (folder), ``reuse_scans`` (bool), ``plan`` (EvalPlan dump),
    ``config`` (keyword arguments of ``roboseg_app.config.load_config``: the config is rebuilt here, so a worker
    never depends on another process's view of the config models).

    Returns ``{"object", "seed", "recording", "scan", "segmentation": [...], "geometry": [...], "grasping": [...],
    "wall_s"}``, or the same with ``error`` (and a traceback) when something failed.
    """
    from roboseg_app.config import load_config
    from roboseg_app.eval.plan import EvalPlan

    t0 = time.perf_counter()
    out = {"object": job["object"], "seed": job["seed"], "segmentation": [], "geometry": [], "grasping": []}
    try:
        plan = EvalPlan.model_validate(job["plan"])
        cfg = load_config(**job["config"])
        _evaluate(out, job, plan, cfg)
    except Exception as exc:  # noqa: BLE001 - one failing recording is reported, the others go on
        log.exception("evaluation of %s seed %d failed", job["object"], job["seed"])
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc()
    out["wall_s"] = time.perf_counter() - t0
    gc.collect()
    return out


def _evaluate(out: dict, job: dict, plan, cfg) -> None:
    from roboseg.metrics import load_gt_surface
    from roboseg.perception.sim_segmenter import SimSegmenter
    from roboseg_app.eval.geometry import map_row, run_geometry
    from roboseg_app.eval.grasping import failed_condition_row, run_grasp_condition
    from roboseg_app.eval.recordings import ensure_recording, load_frames
    from roboseg_app.eval.replay import replay_offline
    from roboseg_app.eval.segmentation import base_noise, run_segmentation

    obj, seed = job["object"], int(job["seed"])
    path, scan = ensure_recording(job["recordings"], obj, seed, cfg, reuse=bool(job.get("reuse_scans")))
    out["recording"], out["scan"] = str(path), scan
    t = time.perf_counter()
    meta, frames = load_frames(path)
    out["scan"]["load_s"] = time.perf_counter() - t
    out["scan"]["resolution"] = [frames[0].intrinsics.width, frames[0].intrinsics.height]
    out["scan"]["hand_eye_error_m_rad"] = meta.get("hand_eye_error_m_rad")
    gt = load_gt_surface(Path(path) / "gt_surface.ply", meta["part_names"])
    noise = base_noise(cfg)
    part_names = list(meta["part_names"])
    prompts = list(dict.fromkeys(part_names))
    mapper_cfg = cfg.mapper.model_copy(deep=True)
    mapper_cfg.pose_source = "kinematic"
    # The reference: kinematic poses at the recorded hand-eye error, default noise, the configured K.
    reference = replay_offline(frames, mapper_cfg, SimSegmenter(noise, part_names=part_names, seed=seed), prompts,
                               keep_surface=True)
    out["reference"] = {"top_k": mapper_cfg.voting.top_k, **map_row(reference, gt, frames),
                        "keyframes": len(reference.keyframe_poses), "points": len(reference.map)}
    out["segmentation"] = run_segmentation(reference, frames, meta, gt, mapper_cfg, noise, plan, seed)
    out["geometry"] = run_geometry(frames, meta, gt, mapper_cfg, noise, plan, cfg, seed, reference=reference)
    planning = None
    for c in plan.conditions:
        if c.object_name != obj:
            continue
        if planning is None:
            from roboseg.runtime.grasping import GraspPlanning

            planning = GraspPlanning(cfg)
        try:
            out["grasping"].append(run_grasp_condition(reference.map, gt, c, cfg, seed, planning))
        except Exception as exc:  # noqa: BLE001 - a crash in a library stage is this condition's failure
            log.exception("grasp condition %r on %s seed %d crashed", c.task, obj, seed)
            out["grasping"].append(failed_condition_row(c, seed, exc))
