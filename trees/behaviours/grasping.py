"""Grasp behaviours: propose and index candidates, take the next one, plan it, execute it, verify the lift, retreat.

The order of candidates, the bounds and the fallbacks are the tree's (see ``trees.builder``): a failed plan or a
failed lift makes the attempt sequence fail, and the bounded retry above it takes the next candidate.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from py_trees.common import Status

from roboseg.errors import MotionPlanningError, SafetyStop
from roboseg.runtime import grasping as rt
from roboseg.runtime.results import judge_parts
from trees import keys
from trees.behaviours.base import JobBehaviour, RoboSegBehaviour

log = logging.getLogger(__name__)

# Independent random stream of the grasp proposer (per round).
PROPOSER_STREAM = 21


class ProposeGrasps(JobBehaviour):
    """Run one proposer on the map cloud, assign each candidate the part between its fingers, rank the candidates
    on the target parts by the proposer's score. FAILURE when the proposer cannot run (a missing SDK: the next
    proposer in the selector is tried) or when no candidate lands on a target part."""

    READS = (keys.MAP, keys.MAP_VERSION, keys.TARGETS, keys.GRASP_ROUND)
    WRITES = (keys.PROPOSAL, keys.GRASP_ROUND, keys.CURSOR, keys.EXHAUSTED)
    STAGE = "grasp_proposal"
    WORKER = "compute"
    SUMMARY = "proposals -> part of each -> ranked target candidates"

    def __init__(self, name: str, ctx=None, proposer_index: int = 0, proposer_name: str = "?"):
        super().__init__(name, ctx)
        self.proposer_index = proposer_index
        self.proposer_name = proposer_name

    def start(self):
        ctx = self.ctx
        m = self.get(keys.MAP)
        targets = list(self.get(keys.TARGETS, []) or [])
        if m is None:
            return self.fail("no map")
        proposers = ctx.backends.proposers
        if self.proposer_index >= len(proposers):
            return self.fail("no such proposer configured")
        _name, factory = proposers[self.proposer_index]
        rnd = int(self.get(keys.GRASP_ROUND, 0) or 0) + 1
        rng = np.random.default_rng([ctx.request.seed, PROPOSER_STREAM, rnd])

        def work(job):
            proposer = factory()
            job.report(f"{proposer.name}: proposing on {len(m)} points")
            return rt.propose_on_map(m, targets, proposer, ctx.cfg.grasp, rng)
        return work

    def finish(self, prop: rt.Proposal) -> Status:
        rnd = int(self.get(keys.GRASP_ROUND, 0) or 0) + 1
        self.set(keys.GRASP_ROUND, rnd)
        self.set(keys.PROPOSAL, prop)
        self.set(keys.CURSOR, 0)
        self.set(keys.EXHAUSTED, False)
        s = prop.stats
        if not prop.ok:
            return self.fail(f"{prop.proposer}: {prop.failure.value if prop.failure else 'no target candidates'}: "
                             f"{prop.message}")
        return self.succeed(f"{prop.proposer}: {s.get('n_candidates', 0)} candidates, coverage "
                            f"{s.get('coverage', 0.0):.2f}, {len(prop.ranked)} on {s.get('target_parts')}")


def _attempts_of_round(attempts, rnd):
    return [a for a in attempts if a.round == rnd]


class NextCandidate(RoboSegBehaviour):
    """Take the next target candidate, best score first. FAILURE (and the round marked exhausted) when none is
    left, or when the round's planning or lift-attempt bounds are reached."""

    READS = (keys.PROPOSAL, keys.CURSOR, keys.ATTEMPTS, keys.GRASP_ROUND)
    WRITES = (keys.CANDIDATE, keys.CURSOR, keys.EXHAUSTED)
    STAGE = "selection"
    SUMMARY = "best remaining target candidate"

    def update(self) -> Status:
        prop = self.get(keys.PROPOSAL)
        if prop is None:
            self.set(keys.EXHAUSTED, True)
            return self.fail("no proposal")
        if self.interrupted():
            self.set(keys.EXHAUSTED, True)
            return self.fail(f"not trying more candidates: {self.ctx.stop_flag.reason}")
        run = self.ctx.cfg.run
        rnd = int(self.get(keys.GRASP_ROUND, 1) or 1)
        tried = _attempts_of_round(self.get(keys.ATTEMPTS, []) or [], rnd)
        lifts = [a for a in tried if a.outcome in ("lift_failed", "lifted", "stopped")]
        plans = [a for a in tried if a.outcome == "plan_failed"]
        cursor = int(self.get(keys.CURSOR, 0) or 0)
        why = None
        if len(lifts) >= run.max_lift_attempts:
            why = f"{len(lifts)} lift attempts (run.max_lift_attempts)"
        elif len(tried) >= run.max_plan_attempts:
            why = f"{len(tried)} candidates tried (run.max_plan_attempts)"
        elif cursor >= len(prop.ranked):
            why = f"all {len(prop.ranked)} target candidates tried"
        if why is not None:
            self.set(keys.EXHAUSTED, True)
            last = tried[-1].reason if tried else "none tried"
            return self.fail(f"round {rnd} over after {why}: {len(plans)} unplannable, "
                             f"{sum(a.outcome == 'lift_failed' for a in lifts)} lifts failed; last: {last}")
        idx = prop.ranked[cursor]
        g = prop.candidates[idx]
        att = rt.Attempt(round=rnd, rank=cursor, index=idx, part=g.part, score=float(g.score),
                         proposer=prop.proposer, pose=g.T_base_grasp.to_list())
        self.set(keys.CURSOR, cursor + 1)
        self.set(keys.CANDIDATE, att)
        return self.succeed(f"rank {cursor} (candidate {idx}) on {g.part!r}, score {g.score:.3f}")


class _RecordsAttempts:
    """Mixin: keeps the candidate's Attempt in the attempts list (appended once, updated in place)."""

    def record(self, att: rt.Attempt) -> None:
        attempts = list(self.get(keys.ATTEMPTS, []) or [])
        if not any(a is att for a in attempts):
            attempts.append(att)
        self.set(keys.ATTEMPTS, attempts)


class PlanGraspMotion(_RecordsAttempts, JobBehaviour):
    """IK (collision-vetoed branches) + collision-checked approach and lift + Ruckig timing for the candidate,
    against the current map. FAILURE with the planner's reason (unreachable, collision, joint limit...)."""

    READS = (keys.CANDIDATE, keys.PROPOSAL, keys.MAP, keys.MAP_VERSION, keys.ATTEMPTS)
    WRITES = (keys.MOTION, keys.ATTEMPTS)
    STAGE = "planning"
    WORKER = "compute"
    SUMMARY = "IK + collision + Ruckig"

    def start(self):
        ctx = self.ctx
        att = self.get(keys.CANDIDATE)
        prop = self.get(keys.PROPOSAL)
        m = self.get(keys.MAP)
        version = self.get(keys.MAP_VERSION)
        grasp = prop.candidates[att.index]
        q_start = np.asarray(ctx.cell.arm.joint_positions(), dtype=np.float64)

        def work(job):
            if ctx.planning is None:
                job.report("building the collision model")
                ctx.planning = ctx.backends.make_planning()
            ctx.planning.set_scene(m.points, version)
            job.report(f"planning candidate {att.index}")
            t0 = time.perf_counter()
            try:
                motion = ctx.planning.plan(grasp, q_start)
            except MotionPlanningError as exc:
                return None, exc, time.perf_counter() - t0
            return motion, None, time.perf_counter() - t0
        return work

    def finish(self, result) -> Status:
        motion, err, dt = result
        att = self.get(keys.CANDIDATE)
        att.planning_s = dt
        if err is not None:
            att.outcome, att.reason = "plan_failed", str(err)
            self.record(att)
            return self.fail(f"candidate {att.index}: {err}")
        att.outcome = "planned"
        self.record(att)
        self.set(keys.MOTION, motion)
        return self.succeed(f"candidate {att.index}: {motion.duration:.1f} s of motion, branch {motion.ik_branch}")


class ExecuteGrasp(_RecordsAttempts, JobBehaviour):
    """Open, move to the pre-grasp, approach, close, lift, hold, then place back and release (or release where it
    is when the lift did not hold). FAILURE only when the arm was stopped; the lift is judged by VerifyLift."""

    READS = (keys.CANDIDATE, keys.MOTION, keys.TARGETS, keys.REQUEST, keys.ATTEMPTS, keys.DISCOVERY)
    WRITES = (keys.EXECUTION, keys.ATTEMPTS)
    STAGE = "execution"
    MOVES_ARM = True
    SUMMARY = "approach, close, lift, hold, place back"

    def start(self):
        ctx = self.ctx
        motion = self.get(keys.MOTION)
        req = self.get(keys.REQUEST)
        judge = judge_parts(req, self.get(keys.TARGETS, []), self.get(keys.DISCOVERY))
        exe_cfg = ctx.cfg.motion.execution

        def work(job):
            job.report(f"executing {motion.duration:.1f} s of motion")
            verifier = ctx.cell.lift_verifier(judge, exe_cfg)
            return rt.execute_grasp(ctx.cell, motion, verifier, exe_cfg)
        return work

    def finish(self, res) -> Status:
        att = self.get(keys.CANDIDATE)
        att.execution_s = res.duration_s
        att.stages = list(res.stages)
        att.verification = res.verification.to_dict() if res.verification is not None else None
        self.set(keys.EXECUTION, res)
        if res.stopped:
            att.outcome, att.reason = "stopped", res.error or "arm stopped"
            self.record(att)
            return self.fail(f"candidate {att.index}: the arm was stopped during {_next_stage(res.stages)}")
        self.record(att)
        return self.succeed(f"candidate {att.index}: {' > '.join(res.stages)}")


def _next_stage(stages: list[str]) -> str:
    order = ["open", "to_pregrasp", "approach", "close", "lift", "hold", "verify", "place", "release", "retreat"]
    for s in order:
        if s not in stages:
            return s
    return "the motion"


class VerifyLift(_RecordsAttempts, RoboSegBehaviour):
    """SUCCESS when the lift held (physical success, from the cell's verifier); FAILURE with the verifier's reason.
    Part success is recorded, never acted on: the tree does not steer by ground truth."""

    READS = (keys.CANDIDATE, keys.EXECUTION, keys.ATTEMPTS)
    WRITES = (keys.OUTCOME, keys.ATTEMPTS)
    STAGE = "verification"
    SUMMARY = "object rose and stayed in the fingers"

    def update(self) -> Status:
        att = self.get(keys.CANDIDATE)
        res = self.get(keys.EXECUTION)
        v = res.verification if res is not None else None
        if v is None:
            att.outcome, att.reason = "lift_failed", "no verification (the gripper never closed)"
            self.record(att)
            return self.fail(att.reason)
        if not v.lifted:
            att.outcome, att.reason = "lift_failed", v.reason
            self.record(att)
            return self.fail(f"candidate {att.index}: lift failed: {v.reason}")
        att.outcome, att.reason = "lifted", v.reason
        self.record(att)
        self.set(keys.OUTCOME, att)
        part = {True: "on the target part", False: "NOT on the target part", None: "part not judged"}[v.part_success]
        return self.succeed(f"candidate {att.index} held ({part}): {v.reason}")


class Retreat(JobBehaviour):
    """After a failed lift: move home along a collision-checked joint path (points between the open fingers are
    allowed: the gripper is where the object was)."""

    READS = (keys.MAP, keys.MAP_VERSION)
    WRITES = ()
    STAGE = "execution"
    MOVES_ARM = True
    SUMMARY = "back home, clear of the object"

    def start(self):
        ctx = self.ctx
        m = self.get(keys.MAP)
        version = self.get(keys.MAP_VERSION)

        def work(job):
            if ctx.planning is None:
                ctx.planning = ctx.backends.make_planning()
            if m is not None:
                ctx.planning.set_scene(m.points, version)
            q0 = ctx.cell.arm.joint_positions()
            seg = ctx.planning.plan_move(q0, ctx.cfg.robot.home_q, object_between_fingers=True, name="retreat")
            if not ctx.cell.arm.execute(seg.trajectory):
                raise SafetyStop("the arm was stopped during the retreat")
            return seg.duration
        return work

    def finish(self, duration) -> Status:
        return self.succeed(f"home after {duration:.1f} s")


class ReturnHome(JobBehaviour):
    """End of the run: back to the home pose (a plain joint move: nothing is held any more)."""

    READS = ()
    WRITES = ()
    STAGE = "execution"
    MOVES_ARM = True
    SUMMARY = "home pose"

    def start(self):
        ctx = self.ctx
        if not ctx.cfg.run.return_home:
            return self.succeed("run.return_home is off")

        def work(job):
            if not ctx.cell.move_to(ctx.cfg.robot.home_q):
                raise SafetyStop("the arm was stopped on the way home")
            return True
        return work

    def finish(self, _r) -> Status:
        return self.succeed("home")
