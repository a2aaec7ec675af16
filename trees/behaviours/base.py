"""Base classes of RoboSeg's behaviours: declared blackboard keys, background jobs, world failures as FAILURE.

- :class:`RoboSegBehaviour`: every behaviour declares the blackboard keys it reads (``READS``) and writes
  (``WRITES``); they are registered on its own blackboard client, so the tree picture and the tick log can show
  them, and reading an undeclared key is an error. ``STAGE`` names the per-stage timing the behaviour counts into.
- :class:`JobBehaviour`: ``start()`` (on the tick thread) reads the blackboard and returns the function to run;
  that function runs on one of the run's workers (``WORKER``: ``device`` or ``compute``) while ``update()`` returns
  RUNNING with the job's progress as feedback; ``finish(result)`` (tick thread again) writes the blackboard and
  decides the status. A :class:`roboseg.errors.RoboSegError` from either side is a world failure: FAILURE with the
  error as ``feedback_message``. Any other exception is a bug and propagates out of the tick with the worker's
  traceback.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import Access, Status

from roboseg.errors import RoboSegError
from roboseg.runtime.jobs import Job, JobState

log = logging.getLogger(__name__)


class BugInJob(RuntimeError):
    """A background job raised something that is not a RoboSegError: a bug; carries the worker's traceback."""


class RoboSegBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour with declared blackboard keys and access to the run's context (cell, backends, workers)."""

    READS: tuple[str, ...] = ()
    WRITES: tuple[str, ...] = ()
    STAGE: str = ""
    #: one line for the tree picture and the README: what the behaviour does
    SUMMARY: str = ""

    def __init__(self, name: str, ctx=None):
        super().__init__(name=name)
        self.ctx = ctx
        self.bb = self.attach_blackboard_client(name=name)
        for key in self.READS:
            self.bb.register_key(key=key, access=Access.READ)
        for key in self.WRITES:
            self.bb.register_key(key=key, access=Access.WRITE)
        self._t0: float | None = None

    # --- helpers ---------------------------------------------------------------------------------------------
    def get(self, key: str, default: Any = None) -> Any:
        """A declared key's value, or ``default`` when it was never written."""
        if key not in self.READS and key not in self.WRITES:
            raise KeyError(f"{type(self).__name__} reads {key!r} but does not declare it in READS")
        return self.bb.get(key) if self.bb.exists(key) else default

    def set(self, key: str, value: Any) -> None:
        self.bb.set(key, value, overwrite=True)

    def fail(self, message: str, *, record: bool = True) -> Status:
        """FAILURE with ``message`` as feedback; recorded in the run's failure list (the last one explains a
        failed run in ``result.json``)."""
        self.feedback_message = message
        log.info("%s: FAILURE: %s", self.name, message)
        if record and self.ctx is not None:
            self.ctx.failures.append((self.name, self.STAGE, message))
        return Status.FAILURE

    def succeed(self, message: str = "") -> Status:
        self.feedback_message = message
        if message:
            log.info("%s: %s", self.name, message)
        return Status.SUCCESS

    def interrupted(self) -> bool:
        return self.ctx is not None and self.ctx.stop_flag.is_set()

    # --- stage timing --------------------------------------------------------------------------------------
    def initialise(self) -> None:
        self._t0 = time.perf_counter()
        self.feedback_message = ""

    def terminate(self, new_status: Status) -> None:
        if self._t0 is not None and self.ctx is not None and self.STAGE:
            self.ctx.timings.add(self.STAGE, time.perf_counter() - self._t0)
        self._t0 = None


class JobBehaviour(RoboSegBehaviour):
    """Runs ``start()``'s function on a background worker and polls it; never blocks the tick."""

    WORKER = "device"
    #: stop the arm when this job is interrupted (it moves the robot)
    MOVES_ARM = False

    def __init__(self, name: str, ctx=None):
        super().__init__(name, ctx)
        self.job: Job | None = None
        self._early: Status | None = None

    def start(self) -> Callable[[Job], Any] | Status:
        """Read the blackboard, return the function to run in the background (or a Status to finish at once)."""
        raise NotImplementedError

    def finish(self, result: Any) -> Status:
        """Write the blackboard from the job's result and return SUCCESS or FAILURE."""
        return Status.SUCCESS

    def initialise(self) -> None:
        super().initialise()
        self.job, self._early = None, None
        if self.interrupted():
            self._early = self.fail(f"not started: {self.ctx.stop_flag.reason}")
            return
        try:
            fn = self.start()
        except RoboSegError as exc:
            self._early = self.fail(str(exc))
            return
        if isinstance(fn, Status):
            self._early = fn
            return
        self.job = self.ctx.submit(self.name, fn, worker=self.WORKER)
        if self.MOVES_ARM:
            self.job.on_cancel(self.ctx.stop_arm)

    def update(self) -> Status:
        if self._early is not None:
            return self._early
        job = self.job
        if not job.done and self.interrupted() and not self.MOVES_ARM:
            job.cancel()  # a motion job is left to end by itself: the stopped arm returns within a cycle
            return self.fail(f"interrupted: {self.ctx.stop_flag.reason}")
        if not job.done:
            if job.elapsed_s > self.ctx.cfg.run.stage_timeout_s:
                job.cancel()
                return self.fail(f"timed out after {job.elapsed_s:.0f} s (run.stage_timeout_s); last: "
                                 f"{job.progress or 'no progress reported'}")
            self.feedback_message = job.progress or ("queued" if job.state is JobState.PENDING else "working")
            return Status.RUNNING
        if self.interrupted() and job.state is not JobState.DONE:
            return self.fail(f"interrupted: {self.ctx.stop_flag.reason}" +
                             (f" (after: {job.progress})" if job.progress else ""))
        if job.state is JobState.CANCELLED:
            return self.fail("cancelled")
        if job.state is JobState.FAILED:
            if isinstance(job.error, RoboSegError):
                return self.fail(str(job.error))
            raise BugInJob(f"{self.name}: {type(job.error).__name__}: {job.error}\n--- worker traceback ---\n"
                           f"{job.traceback}") from job.error
        try:
            status = self.finish(job.result)
        except RoboSegError as exc:
            return self.fail(str(exc))
        if self.interrupted():  # the job ended (e.g. the stopped arm returned): record it, then fail
            what = self.feedback_message
            return self.fail(f"interrupted: {self.ctx.stop_flag.reason}" + (f"; {what}" if what else ""))
        return status

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.job is not None and not self.job.done:
            log.info("%s interrupted by the tree: cancelling its job", self.name)
            self.job.cancel()
        super().terminate(new_status)
