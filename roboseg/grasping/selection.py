"""Task-conditioned grasp selection and the whole indexing step (propose -> assign parts -> select).

Selection keeps the candidates on the target parts, ranks them by the proposer's score, and hands them, best first,
to a caller-supplied feasibility check (IK + collision, from the motion planner); the first feasible one wins.
Every way to fail is a ``SelectionResult`` with a ``GraspFailure`` reason the behaviour tree can act on (rescan,
re-resolve the task, fall back to another proposer), never an exception.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from roboseg.errors import RoboSegError
from roboseg.grasping.assignment import PartIndex, coverage
from roboseg.grasping.config import GraspConfig
from roboseg.grasping.grasp import Grasp
from roboseg.grasping.proposer import GraspProposer, make_proposer

log = logging.getLogger(__name__)

# feasible(grasp) -> bool, or (bool, reason)
FeasibilityCheck = Callable[[Grasp], "bool | tuple[bool, str]"]


class GraspFailure(str, Enum):
    """Why no grasp was selected (values are stable strings for reports and the tree)."""

    EMPTY_CLOUD = "empty_cloud"                    # nothing to grasp: rescan
    NO_LABELS = "no_labels"                        # cloud without part labels: rescan / check the segmenter
    UNKNOWN_TARGET_PART = "unknown_target_part"    # the task names a part the map does not have: re-resolve
    NO_CANDIDATES = "no_candidates"                # the proposer found nothing: other proposer / rescan
    NO_TARGET_CANDIDATES = "no_target_candidates"  # candidates exist, none on the target part: rescan that part
    NONE_FEASIBLE = "none_feasible"                # target candidates exist, none reachable: replan / reposition


@dataclass
class SelectionResult:
    """The outcome of selection. ``index`` points into the candidate list; ``tried`` lists (index, reason) of
    target candidates the feasibility check rejected, in the order they were tried."""

    grasp: Grasp | None
    index: int | None
    reason: GraspFailure | None
    message: str
    target_parts: list[str]
    target_candidates: int = 0
    tried: list[tuple[int, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.grasp is not None


def target_candidates(candidates: list[Grasp], target_parts: Iterable[str]) -> Iterator[tuple[int, Grasp]]:
    """(index, grasp) of the candidates on the target parts, best score first (ties keep list order)."""
    targets = set(target_parts)
    on = [(i, g) for i, g in enumerate(candidates) if g.part is not None and g.part in targets]
    yield from sorted(on, key=lambda ig: (-ig[1].score, ig[0]))


def _check(feasible: FeasibilityCheck, grasp: Grasp) -> tuple[bool, str]:
    try:
        res = feasible(grasp)
    except RoboSegError as exc:  # e.g. UnreachableError, MotionPlanningError: this candidate is infeasible
        return False, str(exc)
    if isinstance(res, tuple):
        return bool(res[0]), str(res[1]) if len(res) > 1 else ""
    return bool(res), "" if res else "infeasible"


def select_grasp(candidates: list[Grasp], target_parts: Iterable[str], *, known_parts: Iterable[str] | None = None,
                 feasible: FeasibilityCheck | None = None, max_tries: int | None = None) -> SelectionResult:
    """The best feasible candidate on one of ``target_parts``.

    known_parts: the map's part names; a target outside them is UNKNOWN_TARGET_PART. feasible: called on target
    candidates best first until one passes (None: every candidate is feasible). max_tries: stop after this many.
    """
    targets = list(dict.fromkeys(target_parts))
    if not targets:
        return SelectionResult(None, None, GraspFailure.UNKNOWN_TARGET_PART, "no target part given", targets)
    if known_parts is not None:
        known = set(known_parts)
        missing = [t for t in targets if t not in known]
        if missing:
            return SelectionResult(None, None, GraspFailure.UNKNOWN_TARGET_PART,
                                   f"target part(s) {missing} not in the map; known parts: {sorted(known)}", targets)
    if not candidates:
        return SelectionResult(None, None, GraspFailure.NO_CANDIDATES, "the proposer returned no candidates",
                               targets)
    ranked = list(target_candidates(candidates, targets))
    if not ranked:
        parts = sorted({g.part for g in candidates if g.part is not None})
        return SelectionResult(None, None, GraspFailure.NO_TARGET_CANDIDATES,
                               f"none of {len(candidates)} candidates lands on {targets}; candidates are on "
                               f"{parts or 'no known part'}", targets)
    tried: list[tuple[int, str]] = []
    for n, (i, g) in enumerate(ranked):
        if max_tries is not None and n >= max_tries:
            break
        ok, why = (True, "") if feasible is None else _check(feasible, g)
        if ok:
            log.info("selected candidate %d on %r (score %.3f) after %d rejected", i, g.part, g.score, len(tried))
            return SelectionResult(g, i, None, f"candidate {i} on {g.part!r}, score {g.score:.3f}", targets,
                                   len(ranked), tried)
        tried.append((i, why))
        log.debug("candidate %d on %r infeasible: %s", i, g.part, why)
    return SelectionResult(None, None, GraspFailure.NONE_FEASIBLE,
                           f"all {len(tried)} tried candidates on {targets} are infeasible (last: "
                           f"{tried[-1][1] if tried else 'n/a'})", targets, len(ranked), tried)


def region_of_interest(points: np.ndarray, instance_ids: np.ndarray, margin_m: float) -> np.ndarray:
    """(N,) mask of the points within ``margin_m`` of the axis-aligned bounding box of the labelled points (the
    parts the map knows); everything when margin_m is infinite or nothing is labelled."""
    labelled = instance_ids >= 0
    if not np.isfinite(margin_m) or not labelled.any():
        return np.ones(len(points), bool)
    lo = points[labelled].min(axis=0) - margin_m
    hi = points[labelled].max(axis=0) + margin_m
    return np.all((points >= lo) & (points <= hi), axis=1)


@dataclass
class GraspPlan:
    """Candidates (part-assigned, best first), the selection and the statistics the reports need."""

    candidates: list[Grasp]
    selection: SelectionResult
    stats: dict

    @property
    def ok(self) -> bool:
        return self.selection.ok


def plan_grasp(points, instance_ids, part_of_instance: dict[int, str], target_parts: Iterable[str], *,
               colours=None, normals=None, cfg: GraspConfig | None = None, proposer: GraspProposer | None = None,
               feasible: FeasibilityCheck | None = None, rng: np.random.Generator | None = None) -> GraspPlan:
    """Propose on the map cloud, assign parts, select on ``target_parts``.

    points (N, 3) base frame [m]; instance_ids (N,) int, -1 unlabelled; part_of_instance: id -> part name.
    """
    cfg = cfg or GraspConfig()
    targets = list(dict.fromkeys(target_parts))
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    ids = np.asarray(instance_ids).reshape(-1)
    stats = {"n_points": int(len(pts)), "n_labelled": int(np.count_nonzero(ids >= 0)) if len(ids) else 0,
             "n_candidates": 0, "coverage": 0.0, "target_parts": targets, "target_candidates": 0,
             "selected_part": None, "top1_part": None, "proposer": None, "proposal_time_s": 0.0,
             "assignment_time_s": 0.0, "failure": None}

    def fail(reason: GraspFailure, message: str, candidates: list[Grasp] | None = None) -> GraspPlan:
        stats["failure"] = reason.value
        log.warning("grasp selection failed (%s): %s", reason.value, message)
        return GraspPlan(candidates or [], SelectionResult(None, None, reason, message, targets), stats)

    if len(pts) == 0:
        return fail(GraspFailure.EMPTY_CLOUD, "the map cloud has no points")
    if stats["n_labelled"] == 0:
        return fail(GraspFailure.NO_LABELS, f"none of the cloud's {len(pts)} points carries a part label")
    known = set(part_of_instance.values())
    sel = select_grasp([], targets, known_parts=known)  # validates the targets only
    if sel.reason is GraspFailure.UNKNOWN_TARGET_PART:
        return fail(sel.reason, sel.message)

    proposer = proposer or make_proposer(None, cfg)
    stats["proposer"] = proposer.name
    roi = region_of_interest(pts, ids, cfg.roi_margin_m)
    stats["n_points_proposed_on"] = int(roi.sum())
    if not roi.all():
        log.info("proposing on the %d of %d points within %.3f m of the labelled parts' bounding box (the rest is "
                 "other scene: robot, clutter)", int(roi.sum()), len(pts), cfg.roi_margin_m)
    t0 = time.perf_counter()
    raw = proposer.propose(pts[roi], None if colours is None else np.asarray(colours)[roi],
                           normals=None if normals is None else np.asarray(normals)[roi], rng=rng)
    t1 = time.perf_counter()
    index = PartIndex(pts, ids, part_of_instance, cfg.assignment)
    candidates = sorted(index.assign(raw), key=lambda g: -g.score)
    t2 = time.perf_counter()
    stats.update(n_candidates=len(candidates), coverage=coverage(candidates), proposal_time_s=t1 - t0,
                 assignment_time_s=t2 - t1, top1_part=candidates[0].part if candidates else None)
    selection = select_grasp(candidates, targets, known_parts=known, feasible=feasible)
    stats.update(target_candidates=selection.target_candidates
                 or sum(1 for _ in target_candidates(candidates, targets)),
                 selected_part=selection.grasp.part if selection.grasp else None,
                 failure=selection.reason.value if selection.reason else None)
    if not selection.ok:
        log.warning("grasp selection failed (%s): %s", selection.reason.value, selection.message)
    return GraspPlan(candidates, selection, stats)
