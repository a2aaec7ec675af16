"""Experiment 3, grasp indexing: on the mapper's map of a recorded scan, per object/task condition, the task is
resolved to parts, the proposer's candidates are assigned parts, and the best reachable candidate on the target is
selected (IK + collision-checked grasp motion from home, at most ``run.max_plan_attempts`` tried, as in a run).

Each candidate's *true* part comes from the same assignment rule run on the ground-truth surface (its points
labelled with their part), so "the selection lands on the target part" and "the unfiltered top-1 would have" are
judged against ground truth, not against the map's own labels.
"""

from __future__ import annotations

import logging
import time

import numpy as np

log = logging.getLogger(__name__)


def _gt_parts(candidates, gt, assignment_cfg) -> list[str | None]:
    from roboseg.grasping import PartIndex

    part_of = {i: n for i, n in enumerate(gt.part_names)}
    return [g.part for g in PartIndex(gt.points, gt.part_index, part_of, assignment_cfg).assign(candidates)]


def run_grasp_condition(m, gt, condition, cfg, seed: int, planning=None) -> dict:
    """One row: resolution, candidates, coverage, target-candidate existence, selection vs ground truth, timings."""
    from roboseg.errors import ResolutionError
    from roboseg.grasping import make_proposer, plan_grasp, select_grasp
    from roboseg.motion.trajectory import plan_trajectory
    from roboseg.perception.resolver import make_resolver
    from roboseg.robot.model import RobotModel
    from roboseg.runtime.grasping import GraspPlanning

    judge = condition.target
    row: dict = {"object": condition.object_name, "seed": seed, "task": condition.task, "target": judge}
    t0 = time.perf_counter()
    try:
        res = make_resolver(cfg.perception).resolve(condition.task, m.part_names())
        targets, row["resolution"] = list(res.parts), {"parts": list(res.parts), "method": res.method,
                                                       "reason": res.reason}
    except ResolutionError as exc:
        targets, row["resolution"] = [], {"parts": [], "method": "none", "reason": str(exc)}
    row["resolve_s"] = time.perf_counter() - t0
    row["resolved_to_target"] = judge in targets
    part_of_instance = {int(i): info.part for i, info in m.instances.items()}
    proposer = make_proposer(None, cfg.grasp)
    gp = plan_grasp(m.points, m.instance_ids, part_of_instance, targets or [judge], colours=m.colours,
                    cfg=cfg.grasp, proposer=proposer, feasible=None, rng=np.random.default_rng([seed, 0x6A5]))
    cands = gp.candidates
    gt_part = _gt_parts(cands, gt, cfg.grasp.assignment) if cands else []
    labelled = [i for i, g in enumerate(cands) if g.part is not None]
    on_target_map = [i for i in labelled if cands[i].part in targets]
    row.update({
        "proposer": proposer.name, "candidates": len(cands), "coverage": gp.stats["coverage"],
        "target_candidates": len(on_target_map), "target_candidates_exist": bool(on_target_map),
        "target_candidates_gt": sum(p == judge for p in gt_part),
        "target_candidates_true": sum(gt_part[i] == judge for i in on_target_map),
        "label_precision": (sum(cands[i].part == gt_part[i] for i in labelled) / len(labelled)) if labelled else None,
        "top1_map_part": cands[0].part if cands else None, "top1_gt_part": gt_part[0] if cands else None,
        "top1_on_target": bool(cands) and gt_part[0] == judge,
        "proposal_s": gp.stats["proposal_time_s"], "assignment_s": gp.stats["assignment_time_s"],
    })
    planning = planning or GraspPlanning(cfg)
    planning.set_scene(m.points)
    q_home = np.asarray(cfg.robot.home_q, dtype=np.float64)
    plan_times: list[float] = []

    def feasible(g):
        t = time.perf_counter()
        try:
            motion = planning.plan(g, q_home)
        finally:
            plan_times.append(time.perf_counter() - t)
        return True, f"planned ({motion.duration:.1f} s of motion)"

    t1 = time.perf_counter()
    crash = None
    try:
        sel = select_grasp(cands, targets, known_parts=set(part_of_instance.values()), feasible=feasible,
                           max_tries=cfg.run.max_plan_attempts) if targets else None
    except Exception as exc:  # noqa: BLE001 - a bug in motion planning: this condition's selection failed
        import traceback

        log.exception("grasp-motion planning crashed on %s seed %d", condition.object_name, seed)
        sel, crash = None, f"crashed in grasp-motion planning: {type(exc).__name__}: {exc}"
        row["error"] = traceback.format_exc()
    row["selection_s"] = time.perf_counter() - t1
    row["plan_s"] = plan_times
    if sel is not None and sel.ok:
        g = sel.grasp
        row.update(selected=True, selected_map_part=g.part, selected_gt_part=gt_part[sel.index],
                   selection_on_target=gt_part[sel.index] == judge, selected_rank=len(sel.tried),
                   failure=None)
        model = RobotModel(cfg.robot)
        ik = model.ik(g.tcp_pose(cfg.grasp.gripper.tcp_behind_fingertips_m), RobotModel.TCP, q_current=q_home)
        t2 = time.perf_counter()
        plan_trajectory([q_home, ik.q], cfg.robot)
        row.update(ik_s=ik.time_s, trajectory_s=time.perf_counter() - t2)
    else:
        reason = crash or (sel.reason.value if sel is not None and sel.reason else "unknown_target_part")
        row.update(selected=False, selected_map_part=None, selected_gt_part=None, selection_on_target=False,
                   selected_rank=None, failure=reason,
                   failure_message=sel.message if sel is not None else (crash or row["resolution"]["reason"]))
    row["total_s"] = time.perf_counter() - t0
    log.info("grasp %s s%d %r: %d candidates (coverage %.2f), %d on target; selected %s (GT %s), top-1 GT %s",
             condition.object_name, seed, condition.task, len(cands), row["coverage"], len(on_target_map),
             row["selected_map_part"], row["selected_gt_part"], row["top1_gt_part"])
    return row


def failed_condition_row(condition, seed: int, exc: BaseException) -> dict:
    """The row of a condition whose evaluation crashed (a bug in a stage): nothing selected, the error kept."""
    import traceback

    return {"object": condition.object_name, "seed": seed, "task": condition.task, "target": condition.target,
            "resolution": {"parts": [], "method": "none", "reason": "not reached"}, "resolved_to_target": False,
            "candidates": 0, "coverage": 0.0, "target_candidates": 0, "target_candidates_exist": False,
            "target_candidates_gt": 0, "target_candidates_true": 0, "label_precision": None,
            "top1_map_part": None, "top1_gt_part": None, "top1_on_target": False, "selected": False,
            "selected_map_part": None, "selected_gt_part": None, "selection_on_target": False, "selected_rank": None,
            "failure": f"crashed: {type(exc).__name__}: {exc}", "error": traceback.format_exc(), "plan_s": []}
