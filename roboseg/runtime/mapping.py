"""Scan stages of a run: the mapper service fed while the arm follows a scan trajectory, export, coverage, rescans.

Thin adapters over ``roboseg.mapping`` (the mapper service and the map folder format), ``roboseg.scan`` (viewpoint
planning and streaming a scan on any Arm + Camera) and the segmenter interface. :class:`KeyframeRecorder` wraps
the segmenter the mapper uses and keeps a few of its keyframe results (image + masks) for the run report, so the
report shows what the mapper actually voted with.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.cell import TABLE_TOP_Z_M
from roboseg.errors import MapperError
from roboseg.mapping.io import DEFAULT_TABLE_MARGIN_M, MapData
from roboseg.perception.segmenter import PartMask, Segmenter
from roboseg.scan.config import ScanConfig

log = logging.getLogger(__name__)

# Keyframe results kept for the report (evenly thinned as the scan goes on).
REPORT_KEYFRAMES = 6
# Progress line period during a scan (s, wall clock).
PROGRESS_PERIOD_S = 0.5


class KeyframeRecorder(Segmenter):
    """A segmenter that delegates to another and keeps up to ``keep`` (image, masks) results, evenly spread over
    the calls, for the report. Thread-safe: the mapper calls it from its semantic stream."""

    def __init__(self, inner: Segmenter, keep: int = REPORT_KEYFRAMES):
        self.inner = inner
        self.name = inner.name
        self.simulated = inner.simulated
        self.keep = max(1, int(keep))
        self.calls = 0
        self._step = 1
        self._kept: list[tuple[int, np.ndarray, list[PartMask]]] = []
        self._lock = threading.Lock()

    def segment(self, image_rgb: np.ndarray, prompts: list[str]) -> list[PartMask]:
        masks = self.inner.segment(image_rgb, prompts)
        with self._lock:
            k = self.calls
            self.calls += 1
            if k % self._step == 0:
                self._kept.append((k, np.array(image_rgb, copy=True), list(masks)))
                if len(self._kept) > self.keep:
                    self._step *= 2
                    self._kept = [e for e in self._kept if e[0] % self._step == 0]
        return masks

    def kept(self) -> list[tuple[int, np.ndarray, list[PartMask]]]:
        with self._lock:
            return list(self._kept)

    def close(self) -> None:
        self.inner.close()


def make_mapper(cfg, prompts: list[str], segmenter: Segmenter, *, pose_source: str | None = None):
    """The mapper service (``roboseg.mapping``) over the run's segmenter, voting on ``prompts`` (the part names);
    ``pose_source`` overrides ``mapper.pose_source`` (the tree's fallback to kinematic poses)."""
    from roboseg.mapping.service import MapperService

    mcfg = cfg.mapper if pose_source is None else cfg.mapper.model_copy(update={"pose_source": pose_source})
    return MapperService(mcfg, segmenter=segmenter, prompts=list(prompts))


def odometry_bad_share(status: dict) -> float | None:
    """Share of solved frames whose odometry was rejected (fused gate) or failed; None when odometry did not run.

    A solve that kept the hand-eye refined prior (``odometry_prior_kept``: within the wide gate, beyond the narrow
    one) tracked fine: it counts as good."""
    ok = int(status.get("odometry_accepted", 0)) + int(status.get("odometry_prior_kept", 0))
    bad = int(status.get("odometry_rejected", 0)) + int(status.get("odometry_failed", 0))
    return None if ok + bad == 0 else bad / (ok + bad)


def status_dict(mapper) -> dict:
    """The service's ``status()`` as a plain dict."""
    st = mapper.status()
    if dataclasses.is_dataclass(st):
        return dataclasses.asdict(st)
    if hasattr(st, "to_dict"):
        return st.to_dict()
    return dict(st)


@dataclass
class ScanRecord:
    """One scan or rescan: why, where it looked, how many views/frames, how long (s)."""

    kind: str
    target_m: list[float]
    part: str | None
    views: int
    frames: int
    duration_s: float
    wall_s: float
    completed: bool
    plan_views: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def rescan_config(scan: ScanConfig, rescan) -> ScanConfig:
    """The main scan's settings with the rescan's viewpoint cap (closer, all around the weak part)."""
    return scan.model_copy(update={
        "n_views": rescan.n_views, "distance_min_m": rescan.distance_min_m, "distance_max_m": rescan.distance_max_m,
        "elevation_min_deg": rescan.elevation_min_deg, "elevation_max_deg": rescan.elevation_max_deg,
        "azimuth_span_deg": rescan.azimuth_span_deg, "rings": rescan.rings,
        "min_reachable_fraction": rescan.min_reachable_fraction})


def scan_into_mapper(cell, mapper, target: np.ndarray, scan_cfg: ScanConfig, robot_cfg, rng: np.random.Generator,
                     job, *, kind: str = "scan", part: str | None = None) -> ScanRecord:
    """Plan viewpoints around ``target`` (base frame, m), follow them, and submit every frame to the mapper."""
    from roboseg.robot.model import RobotModel
    from roboseg.scan.runner import execute_scan, plan_scan

    job.report(f"planning {scan_cfg.n_views} viewpoints around {np.round(target, 3).tolist()} m")
    model = RobotModel(robot_cfg)
    plan = plan_scan(model, np.asarray(target, dtype=np.float64), scan_cfg, cell.arm.joint_positions(), rng)
    last = [0.0]
    t_start = cell.arm.time()

    def on_frame(frame: RGBDFrame) -> None:
        mapper.submit(frame)
        now = time.perf_counter()
        if now - last[0] > PROGRESS_PERIOD_S:
            last[0] = now
            job.report(f"frame {frame.index + 1}, {frame.timestamp - t_start:.1f} s of {plan.duration_s:.1f} s "
                       f"of motion ({len(plan.views)} views)")

    stats = execute_scan(cell.arm, cell.camera, plan, scan_cfg.fps, on_frame)
    return ScanRecord(kind, np.asarray(target, float).round(4).tolist(), part, len(plan.views), stats.frames,
                      round(stats.duration_s, 3), round(stats.wall_time_s, 3), stats.completed,
                      [{"q": v.q.round(4).tolist(), "elevation_deg": round(float(np.degrees(v.elevation_rad)), 1),
                        "azimuth_deg": round(float(np.degrees(v.azimuth_rad)), 1),
                        "distance_m": round(v.distance_m, 3)} for v in plan.views])


def drain(mapper, timeout_s: float, job) -> tuple[bool, dict]:
    """Wait (up to ``timeout_s``) until the semantic queue is empty; (drained, status)."""
    job.report(f"waiting for the semantic queue (timeout {timeout_s:.0f} s)")
    ok = bool(mapper.flush(timeout_s))
    st = status_dict(mapper)
    if st.get("last_error"):
        raise MapperError(f"the mapper failed: {st['last_error']}")
    return ok, st


def labelled_object_points(m: MapData) -> MapData:
    """Labelled points above the table (what part coverage and rescan targets are computed on)."""
    return m.instance_cloud(TABLE_TOP_Z_M, DEFAULT_TABLE_MARGIN_M)


def part_coverage(m: MapData, parts: list[str]) -> dict[str, int]:
    """Labelled map points above the table per part name (0 for parts the map does not have)."""
    inst = labelled_object_points(m)
    names = inst.part_of()
    return {p: int(np.count_nonzero(names == p)) for p in parts}


def rescan_target(m: MapData, part: str | None, fallback: np.ndarray) -> np.ndarray:
    """Where a rescan looks: the centre of ``part``'s points if it has some, else the centre of the reconstructed
    object (points above the table), else ``fallback`` (base frame, m)."""
    if part is not None:
        inst = labelled_object_points(m)
        pts = inst.points[inst.part_of() == part]
        if len(pts) >= 3:
            return pts.mean(axis=0)
    above = m.points[m.points[:, 2] > TABLE_TOP_Z_M + DEFAULT_TABLE_MARGIN_M]
    if len(above) >= 3:
        lo, hi = np.percentile(above, 2, axis=0), np.percentile(above, 98, axis=0)
        return (lo + hi) / 2.0
    return np.asarray(fallback, dtype=np.float64)
