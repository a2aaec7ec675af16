"""Grasping benchmark: antipodal proposal time on a 50k-point cloud (target < 0.3 s), part assignment time for
1,000 candidates, the per-object acceptance table (candidates, coverage, candidates per part) on ground-truth-derived
labelled clouds, and kinematic twin trials of the top reachable candidate per graspable part.

``python -m benchmarks.grasping [--no-twin]`` -> benchmarks/results/grasping.json. Timings: wall clock and process
CPU time (the machine may be shared: CPU time is the fairer number then).
"""

from __future__ import annotations

import os
import sys
import time
from collections import Counter

import numpy as np

from benchmarks.common import stats_ms, write_results

PROPOSAL_POINTS = 50_000
ASSIGN_CANDIDATES = 1_000
REPEATS = 5
TARGET_PROPOSAL_S = 0.3


def _cloud(name: str, n_points: int, seed: int):
    from roboseg.grasping.synthetic import labelled_object_cloud
    from roboseg.objects import get_object

    return labelled_object_cloud(get_object(name), n_points, np.random.default_rng(seed))


def proposal_timing() -> dict:
    from roboseg.grasping import GraspConfig, make_proposer

    c = _cloud("watering_can", 80_000, 0)
    rng = np.random.default_rng(1)
    pts = c.points[rng.choice(len(c.points), PROPOSAL_POINTS, replace=len(c.points) < PROPOSAL_POINTS)]
    prop = make_proposer("antipodal", GraspConfig())
    t = time.perf_counter()
    first = prop.propose(pts)
    cold = time.perf_counter() - t
    wall, cpu, stages = [], [], []
    for _ in range(REPEATS):
        t, c0 = time.perf_counter(), time.process_time()
        grasps = prop.propose(pts)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c0)
        stages.append(dict(prop.last_timing))
    return {"object": "watering_can", "points": int(len(pts)), "candidates": len(grasps), "first_call_s": cold,
            "wall": stats_ms(wall), "cpu": stats_ms(cpu), "target_s": TARGET_PROPOSAL_S,
            "meets_target_wall": bool(np.median(wall) < TARGET_PROPOSAL_S),
            "meets_target_cpu": bool(np.median(cpu) < TARGET_PROPOSAL_S),
            "stages_last_s": stages[-1], "counts_last": dict(prop.last_counts), "first_candidates": len(first)}


def assignment_timing() -> dict:
    from dataclasses import replace

    from roboseg.geometry.transforms import Transform
    from roboseg.grasping import GraspConfig, PartIndex, make_proposer

    c = _cloud("mug", 60_000, 2)
    cfg = GraspConfig()
    base = make_proposer("antipodal", cfg).propose(c.points)
    rng = np.random.default_rng(3)
    grasps = []
    while len(grasps) < ASSIGN_CANDIDATES:  # jitter the real proposals into 1,000 candidates
        g = base[len(grasps) % len(base)]
        d = Transform.from_rotvec(rng.normal(0, 0.05, 3), rng.normal(0, 0.003, 3), "grasp", "grasp")
        grasps.append(replace(g, T_base_grasp=g.T_base_grasp @ d))
    build, assign = [], []
    for _ in range(REPEATS):
        t = time.perf_counter()
        index = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment)
        t1 = time.perf_counter()
        out = index.assign(grasps)
        assign.append(time.perf_counter() - t1)
        build.append(t1 - t)
    return {"points": int(len(c.points)), "candidates": len(grasps), "kdtree_build": stats_ms(build),
            "assign": stats_ms(assign), "coverage": sum(g.part is not None for g in out) / len(out)}


def acceptance_table() -> list[dict]:
    from roboseg.grasping import GraspConfig, PartIndex, coverage, make_proposer
    from roboseg.objects import list_objects

    rows = []
    cfg = GraspConfig()
    for k, name in enumerate(list_objects()):
        c = _cloud(name, 30_000, 10 + k)
        g = make_proposer("antipodal", cfg).propose(c.points)
        g = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment).assign(g)
        per = Counter(x.instance_id for x in g)
        parts = [{"index": i, "part": p.name, "graspable": p.graspable, "candidates": per.get(i, 0)}
                 for i, p in enumerate(c.spec.parts)]
        rows.append({"object": name, "source": "ground-truth surface + 1 mm noise + 6-view partial cut",
                     "candidates": len(g), "coverage": coverage(g), "parts": parts,
                     "all_graspable_parts_covered": all(r["candidates"] > 0 for r in parts if r["graspable"])})
        print(f"  {name}: {len(g)} candidates, coverage {coverage(g):.2f}, "
              + ", ".join(f"{r['part']}[{r['index']}]={r['candidates']}" for r in parts), flush=True)
    return rows


def twin_trials() -> dict:
    from roboseg.grasping import GraspConfig, PartIndex, make_proposer, select_grasp
    from roboseg.grasping.synthetic import labelled_object_cloud
    from roboseg.grasping.twin_trial import execute_grasp, reach_check
    from roboseg.motion.collision import CollisionChecker
    from roboseg.objects import get_object, list_objects
    from roboseg.objects.placement import random_placement
    from roboseg.robot.config import RobotConfig
    from roboseg.robot.model import RobotModel
    from roboseg.sim.config import SimConfig
    from roboseg.sim.twin import DigitalTwin

    robot = RobotModel(RobotConfig())
    checker = CollisionChecker(robot)
    cfg = GraspConfig()
    rows = []
    for name in list_objects():
        spec = get_object(name)
        rng = np.random.default_rng(0)
        twin = DigitalTwin(SimConfig(render_scale=0.25, shadows=False), obj=spec,
                           T_base_obj=random_placement(spec, rng))
        T = twin.object_pose()
        c = labelled_object_cloud(spec, 20_000, rng, T_base_obj=T)
        checker.set_scene(c.points)
        g = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment).assign(
            make_proposer("antipodal", cfg).propose(c.points))
        feasible = reach_check(robot, checker)
        for i, part in enumerate(spec.parts):
            if not part.graspable:
                continue
            res = select_grasp([x for x in g if x.instance_id == i], [part.name], feasible=feasible)
            row = {"object": name, "part": part.name, "index": i, "candidates_tried": len(res.tried)}
            if not res.ok:
                row.update(success=False, held=False, part_ok=False, failure=res.reason.value, detail=res.message)
            else:
                twin.reset(T)
                r = execute_grasp(twin, robot, res.grasp, i)
                row.update(success=bool(r.held and r.part_ok), held=r.held, part_ok=r.part_ok, rise_m=r.rise_m,
                           kind=res.grasp.meta.get("kind"), width_m=res.grasp.width_m)
            rows.append(row)
            print(f"  {name} / {part.name}[{i}]: {'ok' if row['success'] else 'FAIL'} "
                  f"{row.get('failure', '')} rise {row.get('rise_m', 0.0):.3f} m", flush=True)
    n_ok = sum(r["success"] for r in rows)
    return {"pairs": len(rows), "succeeded": n_ok, "success_rate": n_ok / max(len(rows), 1), "target": 0.8,
            "trials": rows}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    results = {"load_average": os.getloadavg()}
    print("proposal timing ...", flush=True)
    results["proposal"] = proposal_timing()
    print(f"  median wall {results['proposal']['wall']['median_ms']:.0f} ms, cpu "
          f"{results['proposal']['cpu']['median_ms']:.0f} ms", flush=True)
    print("assignment timing ...", flush=True)
    results["assignment"] = assignment_timing()
    print(f"  median {results['assignment']['assign']['median_ms']:.1f} ms for {ASSIGN_CANDIDATES} candidates",
          flush=True)
    print("acceptance table ...", flush=True)
    results["objects"] = acceptance_table()
    if "--no-twin" not in argv:
        print("twin trials ...", flush=True)
        results["twin"] = twin_trials()
        print(f"  {results['twin']['succeeded']}/{results['twin']['pairs']} graspable object-part pairs held",
              flush=True)
    write_results("grasping", results)


if __name__ == "__main__":
    main()
