"""Report behaviours: assemble and write ``result.json``; the run's final status."""

from __future__ import annotations

import logging

from py_trees.common import Status

from roboseg.runtime.results import RESULT_FILE, assemble_result, write_json_atomic
from trees import keys
from trees.behaviours.base import RoboSegBehaviour

log = logging.getLogger(__name__)


def blackboard_data(get, names) -> dict:
    """{key without '/': value} for the given keys (``get(key, default)``)."""
    return {k.lstrip("/"): get(k) for k in names}


class Report(RoboSegBehaviour):
    """Assemble ``result.json`` from the blackboard (outcome, why it failed, chosen grasp, attempts, timings)."""

    READS = tuple(k for k in keys.ALL if k != keys.RESULT)
    WRITES = (keys.RESULT,)
    STAGE = "report"
    SUMMARY = "result.json"

    def update(self) -> Status:
        ctx = self.ctx
        status = reason = None
        if ctx.stop_flag.is_set():
            status = "interrupted"
            reason = f"interrupted ({ctx.stop_flag.reason}) during {ctx.interrupted_during or 'the run'}"
        result = assemble_result(ctx, blackboard_data(self.get, self.READS), status=status, failure_reason=reason)
        self.set(keys.RESULT, result)
        write_json_atomic(self.ctx.path(RESULT_FILE), result)
        self.ctx.add_artefact("result", self.ctx.run_dir / RESULT_FILE)
        word = "SUCCESS" if result["success"] else "FAILURE"
        return self.succeed(f"{word}: physical {result['physical_success']}, part {result['part_success']}"
                            + (f"; {result['failure_reason']}" if result["failure_reason"] else ""))


class TaskOutcome(RoboSegBehaviour):
    """SUCCESS when the task succeeded (lift held, on the right part where that can be judged), else FAILURE
    with the run's failure reason: the tree's final status is the run's."""

    READS = (keys.RESULT,)
    WRITES = ()
    STAGE = ""
    SUMMARY = "the run's verdict"

    def update(self) -> Status:
        result = self.get(keys.RESULT) or {}
        if result.get("success"):
            return self.succeed("task done")
        return self.fail(result.get("failure_reason") or "task failed", record=False)
