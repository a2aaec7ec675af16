"""Tick the task tree until it finishes: live progress, the tick log, Ctrl-C handling.

Ctrl-C (SIGINT) while ticking goes through :class:`roboseg.motion.safety.InterruptGuard`: it sets the run's stop flag
and calls ``arm.stop()`` at once (the arm decelerates within one control cycle); the tree then keeps ticking, every
behaviour not yet started fails with "interrupted", the report is still written, and the run ends marked
interrupted. A second Ctrl-C raises KeyboardInterrupt as usual.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from typing import TextIO

import py_trees
from py_trees.common import Status

from roboseg.motion.safety import InterruptGuard
from trees.render import TickLog, walk

log = logging.getLogger(__name__)

# After a Ctrl-C the tree gets this long (s) to fail its way to the report before the runner gives up on it.
INTERRUPT_GRACE_S = 30.0
# A running behaviour's feedback is printed again at most this often (s).
PROGRESS_REPEAT_S = 3.0
# The live tree picture is redrawn at most this often (s).
LIVE_PICTURE_PERIOD_S = 2.0


class _ArmStopper:
    """What the interrupt guard stops: the run's arm (looked up at signal time: the cell connects in setup)."""

    def __init__(self, ctx):
        self.ctx = ctx

    def stop(self) -> None:
        self.ctx.stop_arm()


class Progress:
    """One line per leaf behaviour that starts or ends, and the running one's feedback every few seconds."""

    def __init__(self, root: py_trees.behaviour.Behaviour, stream: TextIO | None = None, *, show_tree: bool = False):
        self.stream = stream or sys.stdout
        self.root = root
        self.show_tree = show_tree
        self.leaves = [(nid, n) for nid, _p, n in walk(root) if not n.children]
        self.prev: dict[str, str] = {}
        self.started: dict[str, float] = {}
        self.last_print: dict[str, float] = {}
        self.t0 = time.perf_counter()

    def _line(self, text: str) -> None:
        print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=self.stream, flush=True)

    def update(self) -> None:
        now = time.perf_counter()
        changed = False
        for nid, n in self.leaves:
            st = n.status.value
            old = self.prev.get(nid, "INVALID")
            if st != old:
                changed = True
                self.prev[nid] = st
                if st == "RUNNING":
                    self.started[nid] = now
                    self.last_print[nid] = now
                    self._line(f"> {n.name} ...")
                elif st in ("SUCCESS", "FAILURE"):
                    dt = now - self.started.pop(nid, now)
                    mark = "ok  " if st == "SUCCESS" else "FAIL"
                    self._line(f"{mark} {n.name} ({dt:.1f} s){': ' + n.feedback_message if n.feedback_message else ''}")
            elif st == "RUNNING" and now - self.last_print.get(nid, now) > PROGRESS_REPEAT_S and n.feedback_message:
                self.last_print[nid] = now
                self._line(f"  {n.name}: {n.feedback_message}")
        if changed and self.show_tree:
            print(py_trees.display.unicode_tree(self.root, show_status=True), file=self.stream, flush=True)


class LiveTreePicture:
    """Redraws ``path`` (an SVG of the tree coloured by status) in a background thread whenever statuses changed,
    at most every ``period_s``: open it in a browser to watch the run."""

    def __init__(self, root: py_trees.behaviour.Behaviour, path, period_s: float = LIVE_PICTURE_PERIOD_S):
        from trees.render import structure

        self.root, self.path, self.period_s = root, path, period_s
        self.nodes = structure(root)
        self._latest = None
        self._last_drawn = None
        self._cv = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="roboseg-live-tree", daemon=True)
        self._thread.start()

    def update(self) -> None:
        from trees.render import statuses

        st = statuses(self.root)
        key = tuple((k, v[0]) for k, v in sorted(st.items()))
        with self._cv:
            if key != self._last_drawn:
                self._latest = (key, st)
                self._cv.notify()

    def _loop(self) -> None:
        from trees.render import render

        while True:
            with self._cv:
                while self._latest is None and not self._stop:
                    self._cv.wait()
                if self._latest is None:
                    return
                key, st = self._latest
                self._latest = None
            try:
                render(self.nodes, self.path, "svg", st, title="RoboSeg task tree (live)")
                self._last_drawn = key
            except Exception as exc:  # noqa: BLE001 - a missing graphviz must not stop a run
                log.warning("live tree picture: %s", exc)
                return
            with self._cv:  # rate limit, but wake up at once on close
                if not self._stop:
                    self._cv.wait(self.period_s)

    def close(self) -> None:
        """Stop redrawing; the picture is left showing the last tick."""
        self.update()
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(5.0)


class TreeRunner:
    """Set the tree up (devices connect there), then tick it every ``period_s`` until it ends."""

    def __init__(self, root: py_trees.behaviour.Behaviour, ctx, *, period_s: float, tick_log: TickLog | None = None,
                 progress: Progress | None = None, live: LiveTreePicture | None = None):
        self.live = live
        self.root = root
        self.ctx = ctx
        self.period_s = period_s
        self.tree = py_trees.trees.BehaviourTree(root)
        self.tick_log = tick_log
        self.progress = progress
        self.ticks = 0
        self.interrupted_at: float | None = None

    def setup(self) -> None:
        self.tree.setup()

    def run(self) -> Status:
        t0 = time.perf_counter()
        with InterruptGuard(_ArmStopper(self.ctx), flag=self.ctx.stop_flag) as guard:
            while True:
                self.tree.tick()
                tip = self.tree.tip()
                if self.tick_log is not None:
                    self.tick_log.record(self.ticks, time.perf_counter() - t0, tip)
                self.ticks += 1
                if self.progress is not None:
                    self.progress.update()
                if self.live is not None:
                    self.live.update()
                if self.root.status in (Status.SUCCESS, Status.FAILURE):
                    break
                if guard.interrupted and self.interrupted_at is None:
                    self.interrupted_at = time.perf_counter()
                    self.ctx.interrupted_during = tip.name if tip is not None else "?"
                    log.warning("interrupted during %r: the arm is stopped, finishing the run folder",
                                self.ctx.interrupted_during)
                if self.interrupted_at is not None and time.perf_counter() - self.interrupted_at > INTERRUPT_GRACE_S:
                    log.error("the tree did not finish within %.0f s of the interrupt; giving up on it",
                              INTERRUPT_GRACE_S)
                    self.root.stop(Status.INVALID)
                    break
                time.sleep(self.period_s)
        return self.root.status
