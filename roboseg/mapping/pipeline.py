"""Map a finite sequence of frames (a recording or a scan held in memory) with the mapper service, end to end."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

from roboseg.camera.frame import RGBDFrame
from roboseg.errors import MapperError
from roboseg.mapping.config import MapperConfig
from roboseg.mapping.io import MapData
from roboseg.mapping.service import MapperService, MapperStatus
from roboseg.perception.segmenter import Segmenter

log = logging.getLogger(__name__)


@dataclass
class MapResult:
    map: MapData
    status: MapperStatus
    wall_s: float
    drained: bool
    #: (frame index, pose status, T_base_cam fused) of every fused frame, in fusion order.
    poses: list = field(default_factory=list)


def map_frames(frames: Iterable[RGBDFrame], cfg: MapperConfig, segmenter: Segmenter, prompts: list[str], *,
               flush_timeout_s: float = 600.0, realtime_fps: float | None = None) -> MapResult:
    """Submit every frame, wait for both streams to drain, and return the map with the service's status.

    realtime_fps: submit at this rate (wall clock) instead of as fast as possible.
    """
    t0 = time.perf_counter()
    # Replaying as fast as possible: nothing is dropped (deterministic); paced like a camera: live behaviour.
    svc = MapperService(cfg, segmenter=segmenter, prompts=prompts, lossless=not realtime_fps).start()
    try:
        period = 1.0 / realtime_fps if realtime_fps else 0.0
        for n, frame in enumerate(frames):
            if period:
                delay = t0 + n * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            svc.submit(frame, block=not realtime_fps)
        drained = svc.flush(flush_timeout_s)
        if not drained:
            log.warning("mapper did not drain within %.0f s; exporting what it has", flush_timeout_s)
        data = svc.snapshot()
    finally:
        status = svc.stop()
    if status.last_error:
        raise MapperError(status.last_error)
    data.meta["status"] = status.to_dict()
    if svc.hand_eye is not None:
        data.meta["hand_eye_refinement"] = svc.hand_eye_report()
    return MapResult(data, status, time.perf_counter() - t0, drained, list(svc.pose_log))
