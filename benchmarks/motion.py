"""Motion benchmark: IK per solve, Ruckig per trajectory, collision check per configuration, full grasp plan.

Targets (this machine): IK < 2 ms, Ruckig < 0.1 ms per trajectory computation, full grasp plan < 100 ms.
The machine's load average is recorded with the numbers (other work on its 2 cores inflates them).
"""

from __future__ import annotations

import os
import time

import numpy as np

from benchmarks.common import stats_ms, write_results
from roboseg.errors import MotionPlanningError, UnreachableError
from roboseg.geometry.transforms import Transform
from roboseg.motion.collision import CollisionChecker
from roboseg.motion.grasp_motion import GraspMotionPlanner
from roboseg.motion.trajectory import JointLimits, _segment
from roboseg.objects import get_object, sample_surface
from roboseg.robot.model import RobotModel

N_IK = 200
N_RUCKIG = 500
N_COLLISION = 300
N_PLANS = 10
TARGETS_MS = {"ik": 2.0, "ruckig": 0.1, "grasp_plan": 100.0}
OBJECT_CENTRE = np.array([0.45, 0.10, 0.0])
TABLE_POINTS = 20000


def _grasp_poses(rng, n):
    """Top-down-ish TCP poses over the object region (what grasping asks for)."""
    poses = []
    for _ in range(n):
        p = OBJECT_CENTRE + [rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), rng.uniform(0.03, 0.12)]
        tilt = rng.uniform(-0.6, 0.6, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        R = Transform.from_xyz_rpy((0, 0, 0), (np.pi + tilt[0], tilt[1], yaw)).rotation
        poses.append(Transform.from_rt(R, p, "base", "tcp"))
    return poses


def main() -> dict:
    load_before = os.getloadavg()[0]
    model = RobotModel()
    rng = np.random.default_rng(0)

    # IK per solve: from home (cold) and from a nearby configuration (warm, as along a Cartesian path)
    ik_cold, ik_warm, fails = [], [], 0
    for T in _grasp_poses(rng, N_IK):
        try:
            r = model.ik(T, q_current=model.home_q)
        except UnreachableError:
            fails += 1
            continue
        ik_cold.append(r.time_s)
        m = T.matrix.copy()
        m[2, 3] += 0.005
        ik_warm.append(model.ik(Transform(m, "base", "tcp"), q_current=r.q, n_random_seeds=0, max_solutions=1).time_s)

    # Ruckig: time-optimal rest-to-rest computation per trajectory (6 DoF), without sampling
    limits = JointLimits.from_config(model.cfg)
    rk = []
    for _ in range(N_RUCKIG):
        q0, q1 = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-np.pi, np.pi, 6)
        t0 = time.perf_counter()
        _segment(q0, q1, limits)
        rk.append(time.perf_counter() - t0)

    # collision checks per configuration
    checker = CollisionChecker(model)
    mug = get_object("mug")
    # mug handle pointing to -y (yaw -90 deg), as in tests/test_motion_twin.py
    T_obj = Transform.from_rt([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], OBJECT_CENTRE, "base", "obj")
    obj_pts = T_obj.apply(sample_surface(mug, 8000, np.random.default_rng(1)).points)
    table = np.column_stack([rng.uniform(0.2, 0.7, TABLE_POINTS), rng.uniform(-0.15, 0.35, TABLE_POINTS),
                             rng.normal(0.0, 0.001, TABLE_POINTS)])
    qs = [model.home_q + rng.normal(0, 0.3, 6) for _ in range(N_COLLISION)]
    coll = {}
    for name, scene, kw in (("no_scene", None, {}), ("scene", np.vstack([obj_pts, table]), {}),
                            ("scene_object_allowed", np.vstack([obj_pts, table]),
                             {"allow_object_between_fingers": True}),
                            ("scene_with_distance", np.vstack([obj_pts, table]), {"with_distance": True})):
        t0 = time.perf_counter()
        kept = checker.set_scene(scene)
        build = time.perf_counter() - t0
        ts = []
        for q in qs:
            t0 = time.perf_counter()
            checker.check(q, 0.05, **kw)
            ts.append(time.perf_counter() - t0)
        coll[name] = {**stats_ms(ts), "scene_points": kept, "scene_build_ms": build * 1e3}

    # full grasp plans: box-like top grasps of the mug body rim and the mug handle
    checker.set_scene(np.vstack([obj_pts, table]))
    planner = GraspMotionPlanner(model, checker)
    surf = sample_surface(mug, 4000, np.random.default_rng(0))
    handle = surf.points[surf.part_index == 1]
    bar = T_obj.apply(np.array([handle[:, 0].max() - 0.0055, 0.0, 0.051]))
    a, x = T_obj.apply_vector([-1.0, 0.0, 0.0]), T_obj.apply_vector([0.0, 1.0, 0.0])
    handle_T = Transform.from_rt(np.column_stack([x, np.cross(a, x), a]), bar, "base", "tcp")
    body = surf.points[surf.part_index == 0]
    rim = T_obj.apply(np.array([body[:, 0].min() + 0.003, 0.0, body[:, 2].max() - 0.012]))
    a2, x2 = np.array([0.0, 0.0, -1.0]), T_obj.apply_vector([1.0, 0.0, 0.0])
    rim_T = Transform.from_rt(np.column_stack([x2, np.cross(a2, x2), a2]), rim, "base", "tcp")
    plans = {}
    for name, T, opening in (("mug_rim_top", rim_T, 0.03), ("mug_handle_side", handle_T, 0.03)):
        ts, checks, failures = [], [], []
        for _ in range(N_PLANS):
            try:
                m = planner.plan(T, opening_m=opening, q_start=model.home_q)
            except MotionPlanningError as exc:
                failures.append(str(exc))
                continue
            ts.append(m.planning_time_s)
            checks.append(m.collision_checks)
        plans[name] = {**stats_ms(ts), "collision_checks": int(np.median(checks)) if checks else 0,
                       "failures": failures[:1]}

    results = {
        "load_average_1min_before": load_before,
        "ik_from_home": stats_ms(ik_cold), "ik_warm_start": stats_ms(ik_warm), "ik_unreachable": fails,
        "ruckig_per_trajectory": stats_ms(rk),
        "collision_check_per_configuration": coll,
        "grasp_plan": plans,
        "targets_ms": TARGETS_MS,
        "load_average_1min_after": os.getloadavg()[0],
    }
    write_results("motion", results)
    return results


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=1))
