"""The result of one task run (``result.json``): outcome, why it failed, what was chosen, per-stage timings.

:func:`assemble_result` builds it from the run's data (the blackboard values, by key) and its context; it is
called by the tree's report behaviour and again by the ``run`` command when the tree did not get that far
(Ctrl-C, a crash), so an interrupted run folder still has a complete ``result.json``.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from roboseg.jsonutil import json_default
RESULT_FILE = "result.json"
RESULT_VERSION = 1


def write_json_atomic(path: str | Path, data) -> Path:
    """Write JSON to a temporary file in the same folder, fsync it and rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2, default=json_default)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def judge_parts(request, targets, discovery) -> list[str]:
    """The part names part success is judged against: the request's (a trial plan's target), else the resolved
    target parts under their library names where the discoverer rephrased them."""
    if request.judge_parts:
        return list(request.judge_parts)
    truth = getattr(discovery, "ground_truth", None) or {}
    return [truth.get(t, t) for t in (targets or [])]


def _map_summary(m) -> dict | None:
    if m is None:
        return None
    return {"points": len(m), "labelled_points": int(np.count_nonzero(m.labelled_mask)),
            "instances": [m.instances[i].to_dict() for i in sorted(m.instances)]}


def assemble_result(ctx, data: dict, *, status: str | None = None, failure_reason: str | None = None) -> dict:
    """``result.json`` from the blackboard values ``data`` (key without the leading '/' -> value).

    status: 'success', 'failure', 'interrupted' or 'crashed' (default: success when a lift held, else failure).
    """
    req = ctx.request
    outcome = data.get("outcome")
    attempts = data.get("attempts") or []
    verification = (outcome.verification if outcome is not None else
                    (attempts[-1].verification if attempts else None)) or {}
    physical = bool(outcome is not None and verification.get("lifted"))
    part = verification.get("part_success") if outcome is not None else (False if ctx.cell.can_judge_part_success()
                                                                          else None)
    if outcome is not None and part is None and ctx.cell.can_judge_part_success():
        part = False  # no ground-truth counterpart for the target part: it cannot count as a part success
    success = bool(physical and part is True) if ctx.cell.can_judge_part_success() else bool(physical)
    if status is None:
        status = "success" if success else "failure"
    elif status in ("interrupted", "crashed"):
        success = False
    if failure_reason is None and not success:
        failure_reason = _failure_reason(ctx, physical, part)
    disc = data.get("discovery")
    res = data.get("resolution")
    prop = data.get("proposal")
    selected = None
    if outcome is not None and prop is not None:
        g = prop.candidates[outcome.index]
        selected = {"part": g.part, "score": round(float(g.score), 4), "pose": g.T_base_grasp.to_list(),
                    "pose_frame": "T_base_grasp (x approach, y closing, origin between the fingertips), m",
                    "width_m": round(float(g.width_m), 4), "index": outcome.index, "rank": outcome.rank,
                    "round": outcome.round, "proposer": outcome.proposer, "part_share": g.part_share}
    backends = ctx.backends.describe() if hasattr(ctx.backends, "describe") else {}
    return {
        "version": RESULT_VERSION,
        "status": status,
        "success": bool(success),
        "physical_success": bool(physical),
        "part_success": part,
        "interrupted": status == "interrupted",
        "failure_reason": None if success else failure_reason,
        "object": req.object_name,
        "object_file": req.object_file,
        "task": req.task,
        "seed": req.seed,
        "profile": ctx.cfg.profile,
        "simulated": bool(ctx.cell.simulated),
        "target_parts": list(data.get("targets") or []),
        "judge_parts": judge_parts(req, data.get("targets"), data.get("discovery")),
        "selected_grasp": selected,
        "attempts": [a.to_dict() for a in attempts],
        "n_attempts": len(attempts),
        "verification": verification or None,
        "discovery": disc.to_dict() if disc is not None else None,
        "discovery_failures": list(data.get("discovery_failures") or []),
        "resolution": (res.to_dict() | {"method": res.method}) if res is not None else None,
        "coverage": data.get("coverage"),
        "scans": list(data.get("scans") or []),
        "map": _map_summary(data.get("map")),
        "mapper_status": data.get("mapper_status"),
        "grasp": (dict(prop.stats) | {"ranked_target_candidates": len(prop.ranked)}) if prop is not None else None,
        "grasp_rounds": int(data.get("grasp_round") or 0),
        "preflight": data.get("preflight"),
        "timings_s": ctx.timings.to_dict(),
        "backends": backends,
        "cell": ctx.cell.describe(),
        "ground_truth": ctx.cell.ground_truth() if ctx.cell.simulated else None,
        "failures": [{"node": n, "stage": s, "message": m} for n, s, m in ctx.failures],
        "artefacts": dict(ctx.artefacts),
    }


def _failure_reason(ctx, physical: bool, part) -> str:
    if physical and part is False:
        return "the lift held, but the fingers were not on the requested part"
    if physical and part is None:
        return "the lift held; part success could not be judged"
    if ctx.failures:
        node, stage, msg = ctx.failures[-1]
        return f"{stage or node}: {msg}"
    return "the task did not complete"
