"""IK solve time, FK time, Ruckig time per trajectory and scan-planning time."""

from __future__ import annotations

import time

import numpy as np

from benchmarks.common import stats_ms, write_results
from roboseg.errors import UnreachableError
from roboseg.motion.trajectory import plan_trajectory
from roboseg.robot.model import RobotModel
from roboseg.scan.config import ScanConfig
from roboseg.scan.viewpoints import plan_viewpoints

N_SAMPLES = 200
SCAN_TARGET_M = np.array([0.45, 0.10, 0.05])


def main() -> dict:
    robot = RobotModel()
    rng = np.random.default_rng(0)
    fk_t, ik_t, ik_cold_t, rk_t = [], [], [], []
    ik_cold_failures = 0
    for _ in range(N_SAMPLES):
        q = rng.uniform(-np.pi, np.pi, 6)
        t0 = time.perf_counter()
        T = robot.fk_tcp(q)
        fk_t.append(time.perf_counter() - t0)
        ik_t.append(robot.ik(T, q_current=q + rng.normal(0, 0.1, 6)).time_s)
        try:
            ik_cold_t.append(robot.ik(T, q_current=robot.home_q).time_s)
        except UnreachableError:  # random poses near full stretch: counted, not timed
            ik_cold_failures += 1
        q2 = rng.uniform(-np.pi, np.pi, 6)
        t0 = time.perf_counter()
        plan_trajectory([q, q2], robot.cfg)
        rk_t.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    views = plan_viewpoints(robot, SCAN_TARGET_M, ScanConfig(), robot.home_q)
    scan_plan_s = time.perf_counter() - t0
    results = {
        "fk": stats_ms(fk_t),
        "ik_warm_start": stats_ms(ik_t),
        "ik_from_home": stats_ms(ik_cold_t),
        "ik_from_home_failures": ik_cold_failures,
        "ruckig_trajectory_sampled_8ms": stats_ms(rk_t),
        "scan_viewpoint_planning_s": scan_plan_s,
        "scan_views": len(views),
    }
    write_results("kinematics", results)
    return results


if __name__ == "__main__":
    main()
