"""Wrist-camera render time per frame (colour, depth, labels, noise) at 640x480 and 320x240.

Runs the twin's own renderer on a mug seen from a typical scan distance; reports per-pass and whole-frame
times (``SimCamera.read``: render + depth noise + kinematic pose) and the OpenGL implementation used
(CPU llvmpipe renders far slower than a GPU).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from benchmarks.common import stats_ms, write_results
from roboseg.geometry.transforms import look_at
from roboseg.objects import get_object
from roboseg.objects.placement import random_placement
from roboseg.robot.model import RobotModel
from roboseg.sim.config import SimConfig
from roboseg.sim.devices import make_sim_devices
from roboseg.sim.render import gl_info
from roboseg.sim.twin import DigitalTwin

N_FRAMES = 20
WARMUP_FRAMES = 2
SCALES = {"640x480": 1.0, "320x240": 0.5}
VIEW_DISTANCE_M = 0.4
VIEW_ELEVATION_RAD = math.radians(55.0)


def _time(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def bench_scale(scale: float, shadows: bool) -> dict:
    spec = get_object("mug")
    twin = DigitalTwin(SimConfig(render_scale=scale, shadows=shadows), obj=spec,
                       T_base_obj=random_placement(spec, np.random.default_rng(0)))
    robot = RobotModel(twin.robot_cfg)
    target = twin.object_pose().apply([0.0, 0.0, 0.05])
    eye = target + VIEW_DISTANCE_M * np.array([-math.cos(VIEW_ELEVATION_RAD), 0.0, math.sin(VIEW_ELEVATION_RAD)])
    twin.set_arm_state(robot.ik(look_at(eye, target), frame=RobotModel.CAMERA).q)
    r = twin.renderer
    for _ in range(WARMUP_FRAMES):
        twin.render()
    r.update()
    seg = r._segmentation()
    res = {
        "resolution": f"{twin.intrinsics.width}x{twin.intrinsics.height}",
        "shadows": shadows,
        "scene_update": stats_ms(_time(r.update, N_FRAMES)),
        "colour": stats_ms(_time(r.colour, N_FRAMES)),
        "depth": stats_ms(_time(lambda: r.depth(seg), N_FRAMES)),
        "labels": stats_ms(_time(lambda: r.labels(None), N_FRAMES)),
        "render_all": stats_ms(_time(twin.render, N_FRAMES)),
    }
    with make_sim_devices(twin, seed=0).camera as cam:
        res["sim_camera_read"] = stats_ms(_time(cam.read, N_FRAMES))
    res["gl"] = gl_info(r)
    twin.close()
    return res


def main() -> dict:
    # other processes on a small machine slow CPU (llvmpipe) rendering a lot: record how busy it was
    results = {"frames_per_measurement": N_FRAMES, "load_average_1min_before": os.getloadavg()[0], "runs": []}
    for name, scale in SCALES.items():
        for shadows in (True, False):
            run = bench_scale(scale, shadows)
            results["runs"].append(run)
            print(f"[render] {name} shadows={shadows}: frame {run['render_all']['median_ms']:.1f} ms, "
                  f"SimCamera.read {run['sim_camera_read']['median_ms']:.1f} ms ({run['gl'].get('renderer')})")
    results["load_average_1min_after"] = os.getloadavg()[0]
    write_results("render", results)
    return results


if __name__ == "__main__":
    main()
