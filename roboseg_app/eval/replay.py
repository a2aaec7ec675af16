"""Replays of recorded frames through the real mapper service (``roboseg.mapping.service.MapperService``).

- :func:`replay_offline`: every frame fused and every keyframe voted, deterministically. Frames are submitted
  one at a time and the submitter waits while the keyframe queue is nearly full, so the service never drops a
  keyframe however slow the machine is (live drops are measured by :func:`replay_live`, not here).
- :func:`revote`: the semantic stream alone on the keyframes (and poses) a reference replay selected, with another
  voting configuration or segmenter: the TSDF surface is the reference's, so K and noise variants differ in their
  votes only. It calls the service's own keyframe handler synchronously, so masks are filtered and voted by
  exactly the code the live service runs.
- :func:`replay_live`: frames submitted at the camera rate (wall clock) without blocking, as a live scan does;
  the service drops frames and keyframes when it falls behind, and counts them.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.errors import MapperError
from roboseg.mapping.config import MapperConfig
from roboseg.mapping.io import MapData
from roboseg.perception.segmenter import PartMask, Segmenter

log = logging.getLogger(__name__)

_WAIT_S = 0.001  # polling period of the offline submitter [s]
DRAIN_TIMEOUT_S = 600.0


@dataclass
class Replay:
    """A finished replay: the map, the service's status and timings, the poses it fused and its keyframes."""

    map: MapData
    status: object
    timings: dict[str, list[float]]
    pose_log: list
    keyframe_poses: list
    surface: tuple[np.ndarray, np.ndarray] | None = None  # (points, colours) of the TSDF, for revote()
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)


def _finish(svc, t0: float, keep_surface: bool) -> Replay:
    if not svc.flush(DRAIN_TIMEOUT_S):
        log.warning("mapper did not drain within %.0f s; evaluating what it has", DRAIN_TIMEOUT_S)
    t_snap = time.perf_counter()  # both streams drained
    data = svc.snapshot()
    snapshot_s = time.perf_counter() - t_snap
    # The snapshot's points and colours are the TSDF surface, kept for revote().
    surface = (data.points, data.colours) if keep_surface else None
    status = svc.stop()
    if status.last_error:
        raise MapperError(status.last_error)
    timings = {k: list(v) for k, v in getattr(svc, "timings", {}).items()}
    return Replay(data, status, timings, list(svc.pose_log), list(svc.keyframe_poses), surface,
                  time.perf_counter() - t0, {"drained_at": t_snap, "snapshot_s": snapshot_s,
                                             "tsdf_bytes": svc.tsdf.memory_bytes(), "voxels_voted": len(svc.votes)})


def replay_offline(frames: list[RGBDFrame], cfg: MapperConfig, segmenter: Segmenter, prompts: list[str], *,
                   keep_surface: bool = False) -> Replay:
    """Every frame fused, every keyframe voted (see the module docstring)."""
    from roboseg.mapping.service import MapperService

    t0 = time.perf_counter()
    # lossless: the hand-eye solves run inline too, so the replay does not depend on machine load.
    svc = MapperService(cfg, segmenter=segmenter, prompts=prompts, lossless=True).start()
    # A keyframe is appended without a drop while the queue holds fewer than queue_size; at most two appends
    # (the frame in flight and the one submitted next) can happen before the next check.
    max_queued = max(cfg.keyframes.queue_size - 2, 0)
    try:
        for f in frames:
            while True:
                st = svc.status()
                if st.failed or (st.frames_queued == 0 and st.keyframes_queued <= max_queued):
                    break
                time.sleep(_WAIT_S)
            svc.submit(f, block=True)
        return _finish(svc, t0, keep_surface)
    finally:
        svc.stop()


def replay_live(frames: list[RGBDFrame], cfg: MapperConfig, segmenter: Segmenter, prompts: list[str], *,
                fps: float) -> Replay:
    """Frames submitted at ``fps`` (wall clock) without blocking; ``extra`` holds the live measurements."""
    from roboseg.mapping.service import MapperService

    svc = MapperService(cfg, segmenter=segmenter, prompts=prompts).start()
    try:
        t0 = time.perf_counter()
        for n, f in enumerate(frames):
            delay = t0 + n / fps - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            svc.submit(f)
        t_scan_end = time.perf_counter()
        while True:  # geometry caught up with the camera? (held frames are released by the flush below)
            st = svc.status()
            if st.failed or (st.frames_queued == 0 and st.frames_taken >= len(frames)):
                break
            time.sleep(_WAIT_S)
        t_geometry = time.perf_counter()
        res = _finish(svc, t0, keep_surface=False)
    finally:
        svc.stop()
    res.extra.update(camera_s=t_scan_end - t0, geometry_s=t_geometry - t0, scan_end=t_scan_end,
                     geometry_fps=res.status.frames_fused / max(t_geometry - t0, 1e-9))
    return res


class RecordingSegmenter(Segmenter):
    """Wraps a segmenter and keeps, per call, the masks and the frame's ground-truth labels (for mask IoU)."""

    def __init__(self, inner: Segmenter, part_names: list[str]):
        self.inner = inner
        self.part_names = list(part_names)
        self.name = getattr(inner, "name", type(inner).__name__)
        self.simulated = getattr(inner, "simulated", False)
        self.calls: list[tuple[list[PartMask], np.ndarray | None]] = []

    def segment(self, image_rgb, prompts):
        return self.inner.segment(image_rgb, prompts)

    def segment_frame(self, frame: RGBDFrame, prompts: list[str]) -> list[PartMask]:
        masks = list(self.inner.segment_frame(frame, prompts))
        self.calls.append((masks, frame.labels))
        return masks

    def close(self) -> None:
        self.inner.close()


def revote(reference: Replay, frames: list[RGBDFrame], cfg: MapperConfig, segmenter: Segmenter,
           prompts: list[str]) -> tuple[MapData, dict]:
    """Vote the reference's keyframes (same frames, same poses) with ``cfg.voting`` and ``segmenter``; returns the
    map on the reference's TSDF surface and timings (s)."""
    from roboseg.mapping.service import Keyframe, MapperService, build_map

    if reference.surface is None:
        raise ValueError("revote() needs a reference replay made with keep_surface=True")
    svc = MapperService(cfg, segmenter=segmenter, prompts=prompts)  # never started: no threads
    by_index = {f.index: f for f in frames}
    t0 = time.perf_counter()
    for n, (idx, T) in enumerate(reference.keyframe_poses):
        svc._process_keyframe(Keyframe(by_index[idx], T, n))
    t1 = time.perf_counter()
    data = build_map(reference.surface[0], reference.surface[1], svc.votes, cfg)
    return data, {"voting_s": t1 - t0, "export_s": time.perf_counter() - t1,
                  "keyframes": len(reference.keyframe_poses), "masks_voted": svc.status().masks_voted}


def mask_iou(calls: list[tuple[list[PartMask], np.ndarray | None]], part_names: list[str]) -> dict:
    """Single-view mask IoU per part name (union of the masks labelled p vs the GT pixels of p), pooled over the
    keyframes where p is visible or predicted: sum(intersection) / sum(union); mIoU over the parts."""
    names = list(dict.fromkeys(part_names))
    inter = {p: 0 for p in names}
    union = {p: 0 for p in names}
    per_view: dict[str, list[float]] = {p: [] for p in names}
    for masks, labels in calls:
        if labels is None:
            continue
        gt_name = np.full(labels.shape, "", dtype=object)
        valid = (labels >= 0) & (labels < len(part_names))
        gt_name[valid] = np.asarray(part_names, dtype=object)[labels[valid]]
        for p in names:
            gt = gt_name == p
            pred = np.zeros(labels.shape, bool)
            for m in masks:
                if m.label == p:
                    pred |= np.asarray(m.mask, bool)
            u = int(np.count_nonzero(gt | pred))
            if u == 0:
                continue
            i = int(np.count_nonzero(gt & pred))
            inter[p] += i
            union[p] += u
            per_view[p].append(i / u)
    iou = {p: inter[p] / union[p] for p in names if union[p]}
    return {"iou_per_part": iou, "miou": float(np.mean(list(iou.values()))) if iou else float("nan"),
            "views": len(calls), "mean_view_iou_per_part": {p: float(np.mean(v)) for p, v in per_view.items() if v}}
