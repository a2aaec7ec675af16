"""Simulated-scan time: a default scan (12 views, 30 FPS, 640x480) of the mug in the twin, and per-frame cost."""

from __future__ import annotations

import time

from benchmarks.common import stats_ms, write_results
from roboseg.objects import get_object
from roboseg.scan.config import ScanConfig
from roboseg.sim.config import SimConfig
from roboseg.sim.scan import run_sim_scan

OBJECT = "mug"


def main() -> dict:
    results = {}
    for label, sim in (("640x480", SimConfig()), ("320x240", SimConfig(render_scale=0.5))):
        frame_wall: list[float] = []
        last = [time.perf_counter()]

        def tick(_frame) -> None:
            now = time.perf_counter()
            frame_wall.append(now - last[0])
            last[0] = now

        t0 = time.perf_counter()
        res = run_sim_scan(get_object(OBJECT), seed=0, sim=sim, scan=ScanConfig(), on_frame=tick)
        wall = time.perf_counter() - t0
        results[label] = {
            "object": OBJECT, "views": len(res.plan.views), "frames": res.stats.frames,
            "simulated_s": res.stats.duration_s, "wall_s": wall,
            "real_time_factor": res.stats.duration_s / wall,
            "wall_per_frame_incl_physics": stats_ms(frame_wall[1:]),
        }
        print(f"{label}: {res.stats.frames} frames, {res.stats.duration_s:.1f} s simulated in {wall:.1f} s wall")
    write_results("sim_scan", results)
    return results


if __name__ == "__main__":
    main()
