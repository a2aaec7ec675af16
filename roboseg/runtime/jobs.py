"""Background jobs that the behaviour tree polls: long work runs here, a behaviour's ``update()`` never blocks.

A :class:`Worker` is one long-lived thread that runs submitted jobs in order. Device work (the twin's physics and
its OpenGL renderer, the robot and gripper sockets, the camera) must stay on one thread, so a run uses one
``device`` worker for everything that touches the cell and a ``compute`` worker for CPU work (grasp proposals,
motion planning) that may overlap with it. A :class:`Job` is the handle a behaviour keeps: its state, result or
error (with the traceback of the worker thread), a progress line the job updates, and a cancel flag the job
polls.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import traceback
from collections.abc import Callable
from enum import Enum
from typing import Any

log = logging.getLogger(__name__)

# How long (s) ``Worker.shutdown`` waits for the job in progress before giving up on the thread.
DEFAULT_SHUTDOWN_TIMEOUT_S = 10.0


class JobState(str, Enum):
    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class JobCancelled(Exception):
    """Raised inside a job (by :meth:`Job.check_cancelled`) when its behaviour was interrupted."""


class Job:
    """A unit of background work: ``fn(job)`` runs on a worker thread and returns the result.

    The function may call :meth:`report` to publish a progress line and :meth:`check_cancelled` (or read
    :attr:`cancelled`) to stop early. ``on_cancel`` callbacks run on the caller's thread when :meth:`cancel` is
    called (e.g. ``arm.stop``), so a blocking device call can be cut short.
    """

    def __init__(self, name: str, fn: Callable[["Job"], Any]):
        self.name = name
        self.fn = fn
        self.state = JobState.PENDING
        self.result: Any = None
        self.error: BaseException | None = None
        self.traceback: str = ""
        self.progress: str = ""
        self.submitted_at = time.perf_counter()
        self.started_at: float | None = None
        self.finished_at: float | None = None
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._on_cancel: list[Callable[[], None]] = []

    # --- used by the job function ------------------------------------------------------------------------
    def report(self, message: str) -> None:
        """Publish a one-line progress message (read by the behaviour as its feedback)."""
        self.progress = str(message)

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def check_cancelled(self) -> None:
        if self._cancel.is_set():
            raise JobCancelled(f"job {self.name!r} cancelled")

    def on_cancel(self, callback: Callable[[], None]) -> None:
        """Run ``callback`` when the job is cancelled (at once if it already is)."""
        self._on_cancel.append(callback)
        if self._cancel.is_set():
            callback()

    # --- used by the owner -------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self._done.is_set()

    @property
    def ok(self) -> bool:
        return self.state is JobState.DONE

    @property
    def elapsed_s(self) -> float:
        if self.started_at is None:
            return 0.0
        return (self.finished_at or time.perf_counter()) - self.started_at

    def cancel(self) -> None:
        """Ask the job to stop (it must poll the flag or have registered an ``on_cancel`` callback)."""
        if self._cancel.is_set() or self.done:
            return
        self._cancel.set()
        for cb in list(self._on_cancel):
            try:
                cb()
            except Exception:  # a failing stop callback must not hide the cancellation
                log.exception("cancel callback of job %r failed", self.name)

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the job finished (tests and shutdown only; behaviours poll :attr:`done`)."""
        return self._done.wait(timeout)

    def _run(self) -> None:
        self.started_at = time.perf_counter()
        if self._cancel.is_set():
            self.state = JobState.CANCELLED
        else:
            self.state = JobState.RUNNING
            try:
                self.result = self.fn(self)
                self.state = JobState.CANCELLED if self._cancel.is_set() else JobState.DONE
            except JobCancelled as exc:
                self.error, self.state = exc, JobState.CANCELLED
            except BaseException as exc:  # noqa: BLE001 - surfaced to the owner with its traceback
                self.error = exc
                self.traceback = traceback.format_exc()
                self.state = JobState.FAILED
        self.finished_at = time.perf_counter()
        self._done.set()

    def __repr__(self) -> str:
        return f"Job({self.name!r}, {self.state.value})"


class Worker:
    """One thread that runs jobs in submission order. Start it once; :meth:`shutdown` cancels what is left."""

    def __init__(self, name: str):
        self.name = name
        self._queue: queue.Queue[Job | None] = queue.Queue()
        self._thread = threading.Thread(target=self._loop, name=f"roboseg-{name}", daemon=True)
        self._current: Job | None = None
        self._closed = False
        self._thread.start()

    def submit(self, name: str, fn: Callable[[Job], Any]) -> Job:
        if self._closed:
            raise RuntimeError(f"worker {self.name!r} is shut down")
        job = Job(name, fn)
        self._queue.put(job)
        return job

    def call(self, name: str, fn: Callable[[Job], Any], timeout: float | None = None) -> Any:
        """Run ``fn`` on this worker and wait for it (set-up and tear-down outside the tree's ticks)."""
        job = self.submit(name, fn)
        if not job.wait(timeout):
            job.cancel()
            raise TimeoutError(f"{self.name} worker: {name} did not finish within {timeout} s")
        if job.error is not None and not isinstance(job.error, JobCancelled):
            raise job.error
        return job.result

    @property
    def busy(self) -> bool:
        return self._current is not None

    @property
    def current(self) -> Job | None:
        return self._current

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            self._current = job
            try:
                job._run()
            finally:
                self._current = None

    def shutdown(self, timeout: float = DEFAULT_SHUTDOWN_TIMEOUT_S) -> bool:
        """Cancel pending and running jobs, stop the thread; True when it ended within ``timeout`` s."""
        self._closed = True
        pending = []
        while True:
            try:
                pending.append(self._queue.get_nowait())
            except queue.Empty:
                break
        for job in pending:
            if job is not None:
                job.cancel()
                job._run()  # marks it cancelled without running it
        cur = self._current
        if cur is not None:
            cur.cancel()
        self._queue.put(None)
        self._thread.join(timeout)
        alive = self._thread.is_alive()
        if alive:
            log.warning("%s worker still busy with %r after %.1f s; leaving it", self.name, cur, timeout)
        return not alive
