"""Grasping benchmark: antipodal proposal time on a 50k-point cloud (target < 0.3 s), part assignment time for
1,000 candidates, the per-object acceptance table (candidates, coverage, candidates per part) and kinematic twin
trials of the top reachable candidate per graspable part.

``python -m benchmarks.grasping [--no-twin] [--no-timing] [--maps DIR [--make-maps]] [--seed S]
[--results-name NAME]`` -> benchmarks/results/NAME.json (default grasping.json).

Clouds: with ``--maps DIR``, mapper outputs ``DIR/OBJECT_SEED`` (``roboseg map --object OBJECT --seed SEED --out
...``; ``--make-maps`` runs the mapper for the missing ones, ~1-3 min each); map instances are matched to the
library parts by their points' nearest ground-truth surface labels (``gt_surface.ply``), so the two "pot handle"
parts stay apart. Without it, ground-truth-derived clouds (``roboseg.grasping.synthetic``, a simulated stand-in).
Timings: wall clock and process CPU time, and a NumPy reference operation timed alongside (the machine is shared:
compare against the reference).
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmarks.common import stats_ms, write_results

PROPOSAL_POINTS = 50_000
ASSIGN_CANDIDATES = 1_000
REPEATS = 5
TARGET_PROPOSAL_S = 0.3
TARGET_ASSIGN_S = 0.1
SYNTHETIC_POINTS = 30_000
REFERENCE_ELEMENTS = 10_000_000


@dataclass
class BenchCloud:
    """A labelled cloud of one placed object. ``gt_part``: map instance id -> library part index (or None)."""

    name: str
    points: np.ndarray
    instance_ids: np.ndarray
    part_of_instance: dict[int, str]
    gt_part: dict[int, int | None]
    T_base_obj: object
    spec: object
    source: str
    extra: dict = field(default_factory=dict)


def reference_op_s() -> float:
    """Best of three: a 10M-element float multiply-add (a yardstick for how loaded the machine is)."""
    x = np.ones(REFERENCE_ELEMENTS)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        x = x * 1.0000001 + 1e-9
        best = min(best, time.perf_counter() - t)
    return best


def _synthetic(name: str, n_points: int, seed: int, rng: np.random.Generator | None = None) -> BenchCloud:
    from roboseg.grasping.synthetic import labelled_object_cloud
    from roboseg.objects import get_object
    from roboseg.objects.placement import random_placement

    spec = get_object(name)
    rng = rng if rng is not None else np.random.default_rng(seed)
    c = labelled_object_cloud(spec, n_points, rng, T_base_obj=random_placement(spec, rng))
    return BenchCloud(name, c.points, c.instance_ids, c.part_of_instance, {i: i for i in c.part_of_instance},
                      c.T_base_obj, spec, "ground-truth surface + 1 mm noise + 6-view partial cut (stand-in)")


def _map_cloud(name: str, seed: int, maps_dir: Path, make: bool) -> BenchCloud:
    import json

    import open3d as o3d
    from scipy.spatial import cKDTree

    from roboseg.geometry.transforms import Transform
    from roboseg.mapping.io import load_map
    from roboseg.objects import get_object

    d = maps_dir / f"{name}_{seed}"
    if not (d / "instances.json").exists():
        if not make:
            raise FileNotFoundError(f"no map {d}; run `roboseg map --object {name} --seed {seed} --out {d}` or pass "
                                    "--make-maps")
        from roboseg_app.cli import main as cli

        print(f"  mapping {name} (seed {seed}) -> {d} ...", flush=True)
        if cli(["map", "--object", name, "--seed", str(seed), "--out", str(d)]) != 0:
            raise RuntimeError(f"roboseg map failed for {name}")
    m = load_map(d)
    meta = json.loads((d / "meta.json").read_text())
    T = Transform(np.array(meta["T_base_obj"], dtype=np.float64), "base", "obj")
    gt = o3d.t.io.read_point_cloud(str(d / "gt_surface.ply"))
    gt_pts = gt.point.positions.numpy().astype(np.float64)
    gt_ids = gt.point["part_id"].numpy().reshape(-1).astype(int)
    _, nearest = cKDTree(gt_pts).query(m.points, k=1)
    gt_of_point = gt_ids[nearest]
    gt_part = {}
    for i in m.instances:
        labels = gt_of_point[m.instance_ids == i]
        gt_part[int(i)] = int(np.bincount(labels).argmax()) if len(labels) else None
    metrics = json.loads((d / "metrics.json").read_text()) if (d / "metrics.json").exists() else {}
    return BenchCloud(name, m.points, m.instance_ids.astype(np.int64),
                      {int(i): info.part for i, info in m.instances.items()}, gt_part, T, get_object(name),
                      f"mapper output {d}", {"map_points": int(len(m.points)),
                                              "map_labelled": int(np.count_nonzero(m.instance_ids >= 0)),
                                              "miou": metrics.get("miou")})


def proposal_timing() -> dict:
    from roboseg.grasping import GraspConfig, make_proposer

    c = _synthetic("watering_can", 80_000, 0)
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

    c = _synthetic("mug", 60_000, 2)
    cfg = GraspConfig()
    base = make_proposer("antipodal", cfg).propose(c.points)
    rng = np.random.default_rng(3)
    grasps = []
    while len(grasps) < ASSIGN_CANDIDATES:  # jitter the real proposals into 1,000 candidates
        g = base[len(grasps) % len(base)]
        d = Transform.from_rotvec(rng.normal(0, 0.05, 3), rng.normal(0, 0.003, 3), "grasp", "grasp")
        grasps.append(replace(g, T_base_grasp=g.T_base_grasp @ d))
    build, assign, cpu = [], [], []
    for _ in range(REPEATS):
        t = time.perf_counter()
        index = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment)
        t1, c1 = time.perf_counter(), time.process_time()
        out = index.assign(grasps)
        assign.append(time.perf_counter() - t1)
        cpu.append(time.process_time() - c1)
        build.append(t1 - t)
    pairs = index.assign_arrays(np.stack([g.T_base_grasp.matrix for g in grasps]), [g.width_m for g in grasps],
                                [g.depth_m for g in grasps], [g.height_m for g in grasps]).n_points
    return {"points": int(len(c.points)), "candidates": len(grasps), "index_build": stats_ms(build),
            "assign": stats_ms(assign), "assign_cpu": stats_ms(cpu), "target_s": TARGET_ASSIGN_S,
            "meets_target_wall": bool(np.median(assign) < TARGET_ASSIGN_S),
            "points_in_regions": int(pairs.sum()), "coverage": sum(g.part is not None for g in out) / len(out)}


def _propose(c: BenchCloud, cfg):
    """plan_grasp's own path: region of interest, proposal, assignment (returns candidates and timings)."""
    from roboseg.grasping import PartIndex, make_proposer
    from roboseg.grasping.selection import region_of_interest

    roi = region_of_interest(c.points, c.instance_ids, cfg.roi_margin_m)
    prop = make_proposer("antipodal", cfg)
    t = time.perf_counter()
    raw = prop.propose(c.points[roi])
    t1 = time.perf_counter()
    g = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment).assign(raw)
    return sorted(g, key=lambda x: -x.score), t1 - t, time.perf_counter() - t1


def acceptance_table(clouds: list[BenchCloud]) -> list[dict]:
    from roboseg.grasping import GraspConfig, coverage

    rows = []
    cfg = GraspConfig()
    for c in clouds:
        g, t_prop, t_assign = _propose(c, cfg)
        per_inst = Counter(x.instance_id for x in g)
        per_gt = Counter(c.gt_part.get(x.instance_id) for x in g if x.instance_id is not None)
        parts = [{"index": i, "part": p.name, "graspable": p.graspable, "candidates": per_gt.get(i, 0),
                  "instances": sorted(k for k, v in c.gt_part.items() if v == i)}
                 for i, p in enumerate(c.spec.parts)]
        instances = [{"id": k, "part": c.part_of_instance.get(k), "gt_part_index": c.gt_part.get(k),
                      "candidates": per_inst.get(k, 0)} for k in sorted(c.part_of_instance)]
        rows.append({"object": c.name, "source": c.source, **c.extra, "candidates": len(g), "coverage": coverage(g),
                     "proposal_s": t_prop, "assignment_s": t_assign, "parts": parts, "instances": instances,
                     "kinds": dict(Counter(x.meta.get("kind") for x in g)),
                     "all_graspable_parts_covered": all(r["candidates"] > 0 for r in parts if r["graspable"])})
        print(f"  {c.name}: {len(g)} candidates, coverage {coverage(g):.2f}, "
              + ", ".join(f"{r['part']}[{r['index']}]={r['candidates']}" for r in parts), flush=True)
    return rows


def twin_trials(clouds: list[BenchCloud]) -> dict:
    from roboseg.grasping import GraspConfig, select_grasp
    from roboseg.grasping.twin_trial import CLOSE_FORCE_N, execute_grasp, reach_check
    from roboseg.motion.collision import CollisionChecker
    from roboseg.robot.config import RobotConfig
    from roboseg.robot.model import RobotModel
    from roboseg.sim.config import SimConfig
    from roboseg.sim.twin import DigitalTwin

    robot = RobotModel(RobotConfig())
    checker = CollisionChecker(robot)
    cfg = GraspConfig()
    rows = []
    for c in clouds:
        twin = DigitalTwin(SimConfig(render_scale=0.25, shadows=False), obj=c.spec, T_base_obj=c.T_base_obj)
        T = twin.object_pose()
        checker.set_scene(c.points)
        g, _, _ = _propose(c, cfg)
        feasible = reach_check(robot, checker)
        for i, part in enumerate(c.spec.parts):
            if not part.graspable:
                continue
            on = [x for x in g if x.instance_id is not None and c.gt_part.get(x.instance_id) == i]
            res = select_grasp(on, [part.name], feasible=feasible)
            row = {"object": c.name, "part": part.name, "index": i, "candidates": len(on),
                   "candidates_tried": len(res.tried)}
            if not res.ok:
                row.update(success=False, held=False, part_ok=False, failure=res.reason.value, detail=res.message)
            else:
                twin.reset(T)
                r = execute_grasp(twin, robot, res.grasp, i)
                row.update(success=bool(r.held and r.part_ok), held=r.held, part_ok=r.part_ok, rise_m=r.rise_m,
                           kind=res.grasp.meta.get("kind"), width_m=res.grasp.width_m, score=res.grasp.score,
                           object_pushed_m=r.object_pushed_m)
            rows.append(row)
            print(f"  {c.name} / {part.name}[{i}]: {'ok' if row['success'] else 'FAIL'} {row.get('failure', '')} "
                  f"rise {row.get('rise_m', 0.0):.3f} m ({row['candidates']} candidates, "
                  f"{row['candidates_tried']} infeasible before)", flush=True)
        twin.close()
    n_ok = sum(r["success"] for r in rows)
    return {"pairs": len(rows), "succeeded": n_ok, "success_rate": n_ok / max(len(rows), 1), "target": 0.8,
            "grip_force_n": CLOSE_FORCE_N, "trials": rows}


def main(argv: list[str] | None = None) -> None:
    from roboseg.objects import list_objects

    ap = argparse.ArgumentParser(prog="python -m benchmarks.grasping")
    ap.add_argument("--no-twin", action="store_true", help="skip the twin trials")
    ap.add_argument("--maps", type=Path, default=None, help="folder of mapper outputs OBJECT_SEED")
    ap.add_argument("--make-maps", action="store_true", help="run the mapper for missing maps")
    ap.add_argument("--seed", type=int, default=0, help="placement / map seed")
    ap.add_argument("--no-timing", action="store_true", help="skip the proposal and assignment timings")
    ap.add_argument("--results-name", default="grasping", help="results file benchmarks/results/NAME.json")
    args = ap.parse_args(argv)
    results = {"load_average": os.getloadavg(), "reference_op_s": reference_op_s(),
               "reference_op": f"{REFERENCE_ELEMENTS:,} float64 multiply-adds (NumPy), best of 3"}
    if not args.no_timing:
        print("proposal timing ...", flush=True)
        results["proposal"] = proposal_timing()
        print(f"  median wall {results['proposal']['wall']['median_ms']:.0f} ms, cpu "
              f"{results['proposal']['cpu']['median_ms']:.0f} ms", flush=True)
        print("assignment timing ...", flush=True)
        results["assignment"] = assignment_timing()
        print(f"  median {results['assignment']['assign']['median_ms']:.1f} ms for {ASSIGN_CANDIDATES} candidates",
              flush=True)
    if args.maps is not None:
        clouds = [_map_cloud(n, args.seed, args.maps, args.make_maps) for n in list_objects()]
    else:
        # the twin trials' placement and cloud share one generator, as before
        clouds = [_synthetic(n, SYNTHETIC_POINTS, args.seed) for n in list_objects()]
    results["cloud_source"] = "mapper" if args.maps is not None else "synthetic"
    print("acceptance table ...", flush=True)
    results["objects"] = acceptance_table(clouds)
    if not args.no_twin:
        print("twin trials ...", flush=True)
        results["twin"] = twin_trials(clouds)
        print(f"  {results['twin']['succeeded']}/{results['twin']['pairs']} graspable object-part pairs held",
              flush=True)
    results["reference_op_s_end"] = reference_op_s()
    write_results(args.results_name, results)


if __name__ == "__main__":
    main()
