"""Grasp stages of a run: propose and index candidates on the map, plan one candidate, execute it.

Thin adapters over ``roboseg.grasping`` (proposers, part assignment, selection failures) and ``roboseg.motion``
(IK + collision + Ruckig grasp motions, execution with lift verification). The behaviour tree decides the order
(candidates best first, the next one after a failed plan or a failed lift); nothing here loops over candidates.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roboseg.grasping import Grasp, GraspFailure, GraspProposer, make_proposer, plan_grasp, target_candidates
from roboseg.jsonutil import json_default
from roboseg.mapping.io import MapData

log = logging.getLogger(__name__)

GRASPS_FILE = "grasps.json"
GRASP_STATS_FILE = "grasp_stats.json"
GRASP_PICTURE_FILE = "grasps.png"


@dataclass
class Proposal:
    """Candidates on the map (part-assigned, best first), the target candidates (index into ``candidates``, best
    first), the indexing statistics, and why there is nothing to try (``failure``, None when there is)."""

    proposer: str
    candidates: list[Grasp]
    ranked: list[int]
    stats: dict
    failure: GraspFailure | None = None
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.failure is None and bool(self.ranked)


def propose_on_map(m: MapData, targets: list[str], proposer: GraspProposer, grasp_cfg,
                   rng: np.random.Generator) -> Proposal:
    """Propose on the map's cloud, assign each candidate the part between its fingers, rank the target ones."""
    part_of_instance = {int(i): info.part for i, info in m.instances.items()}
    plan = plan_grasp(m.points, m.instance_ids, part_of_instance, targets, colours=m.colours, cfg=grasp_cfg,
                      proposer=proposer, feasible=None, rng=rng)
    ranked = [i for i, _g in target_candidates(plan.candidates, targets)]
    sel = plan.selection
    failure = sel.reason
    stats = dict(plan.stats)
    stats["proposer"] = proposer.name
    return Proposal(proposer.name, plan.candidates, ranked, stats, failure, sel.message)


def make_proposers(cfg, primary: GraspProposer | None = None) -> list[tuple[str, object]]:
    """(name, factory) of the proposers to try in order: ``grasp.proposer``, then ``run.proposer_fallback``."""
    out: list[tuple[str, object]] = []
    if primary is not None:
        out.append((primary.name, lambda: primary))
    else:
        out.append((cfg.grasp.proposer, lambda: make_proposer(cfg.grasp.proposer, cfg.grasp)))
    fb = cfg.run.proposer_fallback
    if fb and fb != out[0][0]:
        out.append((fb, lambda: make_proposer(fb, cfg.grasp)))
    return out


class GraspPlanning:
    """IK + collision check + Ruckig timing of grasp motions against the current map (``roboseg.motion``)."""

    def __init__(self, cfg):
        from roboseg.motion.collision import CollisionChecker
        from roboseg.motion.grasp_motion import GraspMotionPlanner
        from roboseg.robot.model import RobotModel

        self.cfg = cfg
        self.model = RobotModel(cfg.robot)
        self.checker = CollisionChecker(self.model, cfg.motion.collision)
        self.planner = GraspMotionPlanner(self.model, self.checker, cfg.motion.planning, cfg.robot)
        self.scene_version: object = None

    def set_scene(self, points: np.ndarray, version: object = None) -> int:
        """Obstacle cloud (base frame, m); ``version`` identifies the map so it is only rebuilt when it changes."""
        if version is not None and version == self.scene_version:
            return -1
        kept = self.checker.set_scene(points)
        self.scene_version = version
        log.info("planning scene: %d obstacle points", kept)
        return kept

    def plan(self, grasp: Grasp, q_start):
        """A :class:`roboseg.motion.grasp_motion.GraspMotion`; raises MotionPlanningError with the reason."""
        return self.planner.plan_for_grasp(grasp, q_start=q_start)

    def plan_move(self, q_start, q_goal, *, object_between_fingers: bool = False, name: str = "move"):
        """A collision-checked joint move (a MotionSegment); raises MotionPlanningError."""
        return self.planner.plan_joint_move(q_start, q_goal, name=name, object_between_fingers=object_between_fingers)


@dataclass
class Attempt:
    """One candidate tried: its rank, index, part, score, what happened (``planned`` / ``plan_failed`` /
    ``lift_failed`` / ``lifted`` / ``stopped``) and why, with timings (s)."""

    round: int
    rank: int
    index: int
    part: str | None
    score: float
    proposer: str
    outcome: str = "selected"
    reason: str = ""
    planning_s: float = 0.0
    execution_s: float = 0.0
    verification: dict | None = None
    stages: list[str] = field(default_factory=list)
    pose: list | None = None

    def to_dict(self) -> dict:
        return {"round": self.round, "rank": self.rank, "index": self.index, "part": self.part,
                "score": round(float(self.score), 4), "proposer": self.proposer, "outcome": self.outcome,
                "reason": self.reason, "planning_s": round(self.planning_s, 3),
                "execution_s": round(self.execution_s, 3), "stages": list(self.stages),
                "verification": self.verification, "T_base_grasp": self.pose}


def execute_grasp(cell, motion, verifier, exe_cfg):
    """Run the motion on the cell's arm and gripper (``GraspExecutor``); returns an ExecutionResult."""
    from roboseg.motion.execution import GraspExecutor

    t0 = time.perf_counter()
    res = GraspExecutor(cell.arm, cell.gripper, exe_cfg).execute(motion, verifier)
    log.info("grasp executed in %.1f s wall: %s (stages %s)", time.perf_counter() - t0,
             "success" if res.success else ("STOPPED" if res.stopped else "failed"), res.stages)
    return res


def write_grasps(out_dir: Path, proposal: Proposal, selected: int | None, attempts: list[dict]) -> dict[str, Path]:
    """``grasps.json`` (every candidate, best first, as ``roboseg grasp`` writes it) and ``grasp_stats.json``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    entries = []
    for i, g in enumerate(proposal.candidates):
        d = g.to_dict()
        d["selected"] = i == selected
        entries.append(d)
    paths = {"grasps": out_dir / GRASPS_FILE, "grasp_stats": out_dir / GRASP_STATS_FILE}
    paths["grasps"].write_text(json.dumps(entries, indent=1))
    stats = dict(proposal.stats)
    stats.update(selected_index=selected, target_ranked=proposal.ranked[:50], attempts=attempts,
                 reason=proposal.message,
                 frame_convention="T_base_grasp: x approach, y closing, z finger height, origin between the "
                                  "fingertips")
    paths["grasp_stats"].write_text(json.dumps(stats, indent=1, default=json_default))
    return paths
