"""Everything one task run shares: config, cell, backends, workers, run folder, stop flag and stage timings.

The behaviour tree gets one :class:`RunContext`; behaviours reach the services through it and pass data to each
other on the blackboard. The context owns the two workers (``device``: everything that touches the cell,
``compute``: proposals and motion planning) and shuts them down in :meth:`close`.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from roboseg.motion.safety import StopFlag
from roboseg.runtime.jobs import Job, Worker

log = logging.getLogger(__name__)


class StageTimer:
    """Wall-clock seconds spent per stage (a stage may run several times: rescans, attempts)."""

    def __init__(self):
        self.seconds: OrderedDict[str, float] = OrderedDict()
        self.counts: dict[str, int] = {}
        self.t0 = time.perf_counter()

    def add(self, stage: str, seconds: float) -> None:
        self.seconds[stage] = self.seconds.get(stage, 0.0) + float(seconds)
        self.counts[stage] = self.counts.get(stage, 0) + 1

    def total(self) -> float:
        return time.perf_counter() - self.t0

    def to_dict(self) -> dict:
        out = {k: round(v, 3) for k, v in self.seconds.items()}
        out["total"] = round(self.total(), 3)
        return out


@dataclass
class RunRequest:
    """What a run is asked to do. ``judge_parts``: library part names that count as the right part (trial plans
    name them; default: the parts the task resolves to)."""

    task: str
    object_name: str
    seed: int = 0
    object_file: str | None = None
    judge_parts: list[str] | None = None


@dataclass
class RunContext:
    cfg: Any
    request: RunRequest
    cell: Any
    backends: Any
    run_dir: Path
    stop_flag: StopFlag = field(default_factory=StopFlag)
    timings: StageTimer = field(default_factory=StageTimer)
    mapper: Any = None
    planning: Any = None
    artefacts: dict[str, str] = field(default_factory=dict)
    failures: list[tuple[str, str, str]] = field(default_factory=list)  # (node, stage, message), in order
    keyframes: Any = None  # runtime.mapping.KeyframeRecorder wrapping the mapper's segmenter
    mapper_stopped: bool = False
    interrupted_during: str | None = None  # the behaviour that was running when Ctrl-C came
    workers: dict[str, Worker] = field(default_factory=dict)

    def __post_init__(self):
        self.run_dir = Path(self.run_dir)
        if not self.workers:
            self.workers = {"device": Worker("device"), "compute": Worker("compute")}

    # --- jobs ------------------------------------------------------------------------------------------------
    def submit(self, name: str, fn, worker: str = "device") -> Job:
        if worker not in self.workers:
            raise ValueError(f"unknown worker {worker!r}; workers: {', '.join(self.workers)}")
        return self.workers[worker].submit(name, fn)

    def call(self, name: str, fn, worker: str = "device", timeout: float | None = None):
        return self.workers[worker].call(name, lambda job: fn(), timeout)

    # --- safety ----------------------------------------------------------------------------------------------
    def stop_arm(self) -> None:
        """Stop the arm now (safe from any thread and from a signal handler)."""
        arm = getattr(self.cell, "arm", None)
        if arm is not None:
            try:
                arm.stop()
            except Exception:  # noqa: BLE001 - a stop must never raise into a signal handler
                log.exception("arm.stop() failed")

    # --- artefacts -------------------------------------------------------------------------------------------
    def path(self, relative: str) -> Path:
        p = self.run_dir / relative
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def add_artefact(self, role: str, path: str | Path) -> None:
        p = Path(path)
        try:
            rel = p.relative_to(self.run_dir)
        except ValueError:
            rel = p
        self.artefacts[role] = str(rel)

    def close(self, timeout: float = 10.0) -> None:
        for w in self.workers.values():
            w.shutdown(timeout)
