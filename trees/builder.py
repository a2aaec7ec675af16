"""The task tree of one RoboSeg run.

::

    RoboSeg task run (sequence)
    ├── carry on to the report (failure is success)
    │   └── task (sequence)
    │       ├── preflight
    │       ├── discover parts: first view -> [ retry(VLM) | fallback parts ]
    │       ├── resolve task
    │       ├── scan and map: start mapper -> scan -> drain -> export
    │       │       (odometry / fused poses: [ that -> odometry tracked? | the same with kinematic poses ])
    │       ├── target parts covered: [ coverage | retry(rescan weak part -> drain -> export -> coverage) ]
    │       └── grasp the target part: [ round 1 | rescan once -> round 2 ]
    │               round: [ propose (grasp.proposer) | propose (fallback) ] -> retry-until-exhausted(
    │                        next candidate -> plan -> execute -> [ verify lift | retreat -> fail ] )
    ├── stop mapper, return home (failures ignored)
    ├── report (result.json)
    └── task outcome

Every retry and fallback is a node: the tick log shows which branch ran and why the others failed. Behaviours
get the run's context; without one (``ctx=None``) the tree can be built and drawn with no device connected.
"""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence
from py_trees.decorators import FailureIsSuccess, Retry

from trees import keys
from trees.behaviours.grasping import (ExecuteGrasp, NextCandidate, PlanGraspMotion, ProposeGrasps, Retreat,
                                       ReturnHome, VerifyLift)
from trees.behaviours.mapping import (CheckCoverage, CheckPoseTracking, DrainMapper, ExportMap, RescanWeakPart,
                                      ReuseMap, ScanObject, StartMapper, StopMapper)
from trees.behaviours.perception import CaptureFirstView, DiscoverParts, FallbackParts, ResolveTask
from trees.behaviours.preflight import Preflight
from trees.behaviours.report import Report, TaskOutcome
from trees.decorators import RetryUntilExhausted

ROOT_NAME = "RoboSeg task run"


def proposer_names(cfg) -> list[str]:
    names = [cfg.grasp.proposer]
    fb = cfg.run.proposer_fallback
    if fb and fb != names[0]:
        names.append(fb)
    return names


def _propose(cfg, ctx, suffix: str) -> py_trees.behaviour.Behaviour:
    names = proposer_names(cfg)
    nodes = [ProposeGrasps(f"propose ({n}){suffix}", ctx, proposer_index=i, proposer_name=n)
             for i, n in enumerate(names)]
    if len(nodes) == 1:
        return nodes[0]
    return Selector(f"propose: {' else '.join(names)}{suffix}", memory=True, children=nodes)


def _attempts(cfg, ctx, suffix: str) -> py_trees.behaviour.Behaviour:
    run = cfg.run
    recover = Sequence(f"release, retreat, next{suffix}", memory=True, children=[
        Retreat(f"retreat{suffix}", ctx),
        py_trees.behaviours.Failure(f"try the next candidate{suffix}"),
    ])
    attempt = Sequence(f"attempt next candidate{suffix}", memory=True, children=[
        NextCandidate(f"next candidate{suffix}", ctx),
        PlanGraspMotion(f"plan grasp motion{suffix}", ctx),
        ExecuteGrasp(f"execute grasp{suffix}", ctx),
        Selector(f"lift held?{suffix}", memory=True, children=[VerifyLift(f"verify lift{suffix}", ctx), recover]),
    ])
    bound = run.max_plan_attempts + run.max_lift_attempts
    return RetryUntilExhausted(f"candidates best first{suffix}", attempt, num_failures=bound,
                               exhausted_key=keys.EXHAUSTED)


def _rescan(ctx, suffix: str) -> list[py_trees.behaviour.Behaviour]:
    return [RescanWeakPart(f"rescan weak part{suffix}", ctx), DrainMapper(f"drain mapper{suffix}", ctx),
            ExportMap(f"export map{suffix}", ctx)]


def build_task_tree(cfg, ctx=None) -> py_trees.behaviour.Behaviour:
    """The root of the task tree for ``cfg`` (bounds from ``cfg.run``, discovery attempts, proposers)."""
    run = cfg.run
    discover = Sequence("discover parts", memory=True, children=[
        CaptureFirstView("first view", ctx),
        Selector("parts: VLM, else fallback", memory=True, children=[
            Retry("ask again on a bad answer", DiscoverParts("discover parts (VLM)", ctx),
                  num_failures=cfg.perception.discovery.attempts),
            FallbackParts("fallback parts", ctx),
        ]),
    ])
    reuse = run.reuse_map is not None
    if reuse:  # a debugging run on an earlier run's map: nothing to extend, so no rescans
        scan = ReuseMap("reuse map", ctx)
    elif cfg.mapper.pose_source == "kinematic":
        scan = Sequence("scan and map", memory=True, children=[
            StartMapper("start mapper", ctx), ScanObject("scan object", ctx), DrainMapper("drain mapper", ctx),
            ExportMap("export map", ctx)])
    else:  # odometry / fused poses, and kinematic poses when the odometry does not track
        src = cfg.mapper.pose_source
        scan = Selector(f"map: {src} poses, else kinematic", memory=True, children=[
            Sequence(f"scan and map ({src} poses)", memory=True, children=[
                StartMapper("start mapper", ctx), ScanObject("scan object", ctx), DrainMapper("drain mapper", ctx),
                ExportMap("export map", ctx), CheckPoseTracking("odometry tracked?", ctx)]),
            Sequence("scan and map (kinematic poses)", memory=True, children=[
                StartMapper("start mapper (kinematic)", ctx, pose_source="kinematic"),
                ScanObject("scan object (kinematic)", ctx), DrainMapper("drain mapper (kinematic)", ctx),
                ExportMap("export map (kinematic)", ctx)]),
        ])
    coverage_children = [CheckCoverage("coverage of target parts", ctx)]
    if run.max_coverage_rescans > 0 and not reuse:
        coverage_children.append(Retry(
            "rescan until covered", Sequence("rescan weak part", memory=True, children=[
                *_rescan(ctx, " (coverage)"), CheckCoverage("coverage after rescan", ctx)]),
            num_failures=run.max_coverage_rescans))
    coverage = Selector("target parts covered", memory=True, children=coverage_children)
    rounds = [Sequence("grasp round 1", memory=True, children=[_propose(cfg, ctx, ""), _attempts(cfg, ctx, "")])]
    if run.rescan_after_failures and not reuse:
        rounds.append(Sequence("rescan once, grasp round 2", memory=True, children=[
            *_rescan(ctx, " (round 2)"), _propose(cfg, ctx, " (round 2)"), _attempts(cfg, ctx, " (round 2)")]))
    grasp = Selector("grasp the target part", memory=True, children=rounds) if len(rounds) > 1 else rounds[0]
    task = Sequence("task", memory=True, children=[
        Preflight("preflight", ctx), discover, ResolveTask("resolve task", ctx), scan, coverage, grasp])
    return Sequence(ROOT_NAME, memory=True, children=[
        FailureIsSuccess("carry on to the report", task),
        FailureIsSuccess("stop mapper (always)", StopMapper("stop mapper", ctx)),
        FailureIsSuccess("return home (unless stopped)", ReturnHome("return home", ctx)),
        Report("report", ctx),
        TaskOutcome("task outcome", ctx),
    ])
