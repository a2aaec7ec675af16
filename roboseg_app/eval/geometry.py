"""Experiment 2, geometry by pose source: accuracy, completeness, Chamfer, F1 at 5 / 10 mm of the instance cloud,
and the camera-pose error, for kinematic / odometry / fused poses at the recorded hand-eye error and at larger
ones (kinematic poses re-derived from the recording's joint readings, :func:`recordings.rederive_kinematic`).
"""

from __future__ import annotations

import logging

from roboseg.mapping.config import MapperConfig
from roboseg.perception.sim_segmenter import SimSegmenter, SimSegmenterConfig
from roboseg_app.eval.recordings import pose_errors, rederive_kinematic

log = logging.getLogger(__name__)

GEOMETRY_KEYS = ("accuracy_mm", "completeness_mm", "chamfer_mm", "f1_5mm", "f1_10mm", "miou", "coverage_miou",
                 "instance_cloud_points")


def recorded_error(cfg) -> tuple[float, float]:
    """(mm, deg) of the hand-eye error the twin scanned with."""
    pe = cfg.sim.pose_error
    return (pe.hand_eye_translation_mm, pe.hand_eye_rotation_deg) if pe.enabled else (0.0, 0.0)


def map_row(replay, gt, frames) -> dict:
    """The metrics of one replay (evaluate_map subset, pose error, mapper counters)."""
    from roboseg.metrics import evaluate_map

    m = evaluate_map(replay.map, gt)
    st = replay.status
    pe = pose_errors([(i, T) for i, _status, T in replay.pose_log], frames)
    return {**{k: m[k] for k in GEOMETRY_KEYS}, "pose_error": pe,
            "odometry": {"accepted": st.odometry_accepted, "rejected": st.odometry_rejected,
                         "failed": st.odometry_failed},
            "frames_fused": st.frames_fused, "frames_dropped": st.frames_dropped,
            "keyframes_done": st.keyframes_done, "keyframes_dropped": st.keyframes_dropped,
            "wall_s": replay.wall_s}


def run_geometry(frames, meta: dict, gt, mapper_cfg: MapperConfig, noise: SimSegmenterConfig, plan, cfg,
                 seed: int, reference=None) -> list[dict]:
    """One row per (hand-eye error, pose source). ``reference``: the kinematic replay at the recorded error with
    ``mapper_cfg`` (reused rather than replayed again)."""
    from roboseg_app.eval.replay import replay_offline

    part_names = list(meta["part_names"])
    prompts = list(dict.fromkeys(part_names))
    rec = recorded_error(cfg)
    levels = [(rec, None)] + [(tuple(e), "re-derived") for e in plan.geometry.extra_hand_eye_errors
                              if tuple(e) != rec]
    rows = []
    for (t_mm, r_deg), how in levels:
        if how is None:
            fr, info = frames, {"translation_mm": t_mm, "rotation_deg": r_deg}
        else:
            fr, info = rederive_kinematic(frames, cfg.robot, seed, t_mm, r_deg, rec)
        for src in plan.geometry.pose_sources:
            if how is None and src == mapper_cfg.pose_source and reference is not None:
                rp = reference
            else:
                c = mapper_cfg.model_copy(deep=True)
                c.pose_source = src
                rp = replay_offline(fr, c, SimSegmenter(noise, part_names=part_names, seed=seed), prompts)
            row = {"object": meta["object"], "seed": seed, "hand_eye_mm": t_mm, "hand_eye_deg": r_deg,
                   "hand_eye_poses": how or "recorded", "pose_source": src, **map_row(rp, gt, fr),
                   "rederivation_check": {k: v for k, v in info.items() if k.startswith("check_")} or None}
            rows.append(row)
            log.info("geometry %s s%d hand-eye %.1f mm/%.1f deg %s: acc %.2f comp %.2f mm F1@5 %.3f, pose error "
                     "%.2f mm", meta["object"], seed, t_mm, r_deg, src, row["accuracy_mm"], row["completeness_mm"],
                     row["f1_5mm"], row["pose_error"].get("mean_translation_mm", float("nan")))
    return rows
