"""Experiment 1, part segmentation: fused-map part IoU (K = 1 vs K = 3 voting, over a noise sweep) beside the
simulated segmenter's own single-view mask IoU on the same keyframes.

Every variant re-votes the keyframes of one reference replay (:func:`roboseg_app.eval.replay.revote`), so the
TSDF surface, the keyframes and their poses are identical across variants; at one noise level the segmenter is
seeded identically for every K, so K=1 and K=3 see the very same masks and differ in the voting rule only.
"""

from __future__ import annotations

import logging

from roboseg.mapping.config import MapperConfig
from roboseg.perception.sim_segmenter import SimSegmenter, SimSegmenterConfig

log = logging.getLogger(__name__)

# Upper bounds of the scaled noise (the config's own limits).
_MAX_RATE = 1.0
_MAX_SPURIOUS = 10.0
_MAX_PX = 20


def base_noise(cfg) -> SimSegmenterConfig:
    """The simulated segmenter's noise in ``cfg`` (its ``perception.segmenter.sim`` section when the config has
    one, else the defaults)."""
    section = getattr(cfg.perception.segmenter, "sim", None)
    return section if isinstance(section, SimSegmenterConfig) else SimSegmenterConfig()


def scaled_noise(base: SimSegmenterConfig, level: float) -> SimSegmenterConfig:
    """Every failure rate and pixel magnitude of ``base`` times ``level`` (rates capped at 1); 0 = exact masks."""
    return base.model_copy(update={
        "boundary_jitter_px": int(min(round(base.boundary_jitter_px * level), _MAX_PX)),
        "shift_px": float(min(base.shift_px * level, _MAX_PX)),
        "miss_rate": min(base.miss_rate * level, _MAX_RATE),
        "split_rate": min(base.split_rate * level, _MAX_RATE),
        "confusion_rate": min(base.confusion_rate * level, _MAX_RATE),
        "spurious_rate": min(base.spurious_rate * level, _MAX_SPURIOUS),
    })


def run_segmentation(reference, frames, meta: dict, gt, mapper_cfg: MapperConfig, noise: SimSegmenterConfig,
                     plan, seed: int) -> list[dict]:
    """One row per (K, noise level): map part IoU (5 mm rule), coverage IoU, and the masks' own IoU."""
    from roboseg.metrics import evaluate_map
    from roboseg_app.eval.replay import RecordingSegmenter, mask_iou, revote

    part_names = list(meta["part_names"])
    prompts = list(dict.fromkeys(part_names))
    rows = []
    for level in plan.segmentation.noise_levels:
        noise_cfg = scaled_noise(noise, level)
        views = None
        for k in plan.segmentation.top_k:
            cfg = mapper_cfg.model_copy(deep=True)
            cfg.voting.top_k = k
            seg = RecordingSegmenter(SimSegmenter(noise_cfg, part_names=part_names, seed=seed), part_names)
            data, t = revote(reference, frames, cfg, seg, prompts)
            m = evaluate_map(data, gt)
            if views is None:  # identical masks for every K at this level
                views = mask_iou(seg.calls, part_names)
            rows.append({
                "object": meta["object"], "seed": seed, "top_k": k, "noise_level": level,
                "miou": m["miou"], "iou_per_part": m["iou_per_part"], "coverage_miou": m["coverage_miou"],
                "coverage_iou_per_part": m["coverage_iou_per_part"], "point_accuracy": m["point_accuracy"],
                "mask_miou": views["miou"], "mask_iou_per_part": views["iou_per_part"],
                "instances_per_part": m["instances_per_part"], "keyframes": t["keyframes"],
                "masks_voted": t["masks_voted"], "voting_s": t["voting_s"], "export_s": t["export_s"],
                "noise": noise_cfg.model_dump(mode="json"),
            })
            log.info("segmentation %s s%d K=%d noise x%.1f: mIoU %.3f, coverage mIoU %.3f, mask mIoU %.3f",
                     meta["object"], seed, k, level, m["miou"], m["coverage_miou"], views["miou"])
    return rows
