"""Trial series: a plan of object/task conditions x repeats, a crash-safe results log, resume, per-condition tables.

Plan (YAML)::

    seed: 0                      # base seed; trial seed = seed + 1000 * condition + repeat
    conditions:
      - object: mug              # a library object ... (or object_file: PATH, a GLB/GLTF/OBJ)
        task: lift the mug by its handle
        target: mug handle       # the part that counts as the right one (part success)
        repeats: 3

Results: ``results.jsonl``, one JSON object a line, appended and fsync'ed as soon as a trial ends, with
``condition``, ``repeat``, ``object``, ``task``, ``target``, ``physical_success``, ``part_success``, ``success``,
``failure_reason``, ``run_dir`` (plus ``status``, ``seed``, ``duration_s``, ``time_unix_s``). A crash loses at most
the trial in progress: :func:`read_results` ignores a torn last line and :func:`pending_trials` lists what is left.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from pydantic import Field, ValidationError, model_validator

from roboseg.config_base import Section
from roboseg.errors import ConfigError

log = logging.getLogger(__name__)

RESULTS_FILE = "results.jsonl"
PLAN_COPY = "plan.yaml"
RUNS_DIR = "runs"
SEED_STRIDE_CONDITION = 1000
MAX_REPEATS = 999  # keeps trial seeds of different conditions apart


class Condition(Section):
    """One object/task condition of a trial plan."""

    object: str | None = Field(None, description="library object name (see `roboseg sim objects`)")
    object_file: str | None = Field(None, description="GLB/GLTF/OBJ file whose named sub-meshes are the parts")
    task: str = Field(..., min_length=1, description="task sentence")
    target: str = Field(..., min_length=1, description="part name that counts as the right part (part success)")
    repeats: int = Field(1, ge=1, le=MAX_REPEATS, description="trials of this condition [-]")
    name: str | None = Field(None, description="label in the tables (default: object: task)")

    @model_validator(mode="after")
    def _one_object(self):
        if (self.object is None) == (self.object_file is None):
            raise ValueError("give exactly one of object: NAME or object_file: PATH")
        return self

    @property
    def object_name(self) -> str:
        return self.object if self.object is not None else Path(self.object_file).stem

    @property
    def label(self) -> str:
        return self.name or f"{self.object_name.replace('_', ' ')}: {self.task}"


class TrialPlan(Section):
    seed: int = Field(0, description="base seed of the series")
    conditions: list[Condition] = Field(..., min_length=1, description="object/task conditions")


def load_plan(path: str | Path) -> TrialPlan:
    """Read and validate a plan; ConfigError naming the file and the bad key."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ConfigError("trial plan not found", source=str(p)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", source=str(p)) from None
    if not isinstance(data, dict):
        raise ConfigError("a trial plan is a mapping with 'seed' and 'conditions'", source=str(p))
    try:
        plan = TrialPlan.model_validate(data)
    except ValidationError as exc:
        msg = "; ".join(f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in exc.errors())
        raise ConfigError(msg, source=str(p)) from None
    for c in plan.conditions:
        if c.object_file is not None and not (p.parent / c.object_file).exists() and not Path(c.object_file).exists():
            raise ConfigError(f"object_file {c.object_file!r} does not exist", source=str(p))
    return plan


def plan_digest(plan: TrialPlan) -> str:
    return hashlib.sha256(json.dumps(plan.model_dump(mode="json"), sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Trial:
    condition: int
    repeat: int
    seed: int
    spec: Condition

    @property
    def key(self) -> tuple[int, int]:
        return (self.condition, self.repeat)

    def run_dir_name(self) -> str:
        safe = "".join(ch if ch.isalnum() else "_" for ch in self.spec.object_name)
        return f"c{self.condition:02d}_r{self.repeat:02d}_{safe}"


def all_trials(plan: TrialPlan) -> list[Trial]:
    """Every trial in execution order: condition by condition, repeat by repeat."""
    return [Trial(ci, r, plan.seed + SEED_STRIDE_CONDITION * ci + r, c)
            for ci, c in enumerate(plan.conditions) for r in range(c.repeats)]


def read_results(path: str | Path, *, repair: bool = False) -> list[dict]:
    """The recorded trials. A torn last line (a crash mid-write) is ignored, and cut off when ``repair``."""
    p = Path(path)
    if not p.exists():
        return []
    raw = p.read_bytes()
    out: list[dict] = []
    good_end = 0
    pos = 0
    for line in raw.splitlines(keepends=True):
        end = pos + len(line)
        text = line.strip()
        if text:
            try:
                rec = json.loads(text)
            except json.JSONDecodeError:
                if end < len(raw):
                    raise ConfigError(f"line at byte {pos} is not JSON (only the last line may be torn)",
                                      source=str(p)) from None
                log.warning("%s: ignoring a torn last line (%d bytes) left by a crash", p, len(line))
                break
            if not line.endswith(b"\n"):
                log.warning("%s: last line has no newline; keeping it", p)
            out.append(rec)
        good_end = end
        pos = end
    if repair and good_end < len(raw):
        with open(p, "r+b") as f:
            f.truncate(good_end)
            f.flush()
            os.fsync(f.fileno())
    return out


def append_result(path: str | Path, record: dict) -> None:
    """Append one line and fsync it (and the folder entry the first time)."""
    p = Path(path)
    new = not p.exists()
    line = json.dumps(record, default=str) + "\n"
    with open(p, "a", encoding="utf-8") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())
    if new:
        fd = os.open(p.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def pending_trials(plan: TrialPlan, results: list[dict]) -> list[Trial]:
    """The trials without a recorded result (a skipped trial is recorded, so it is not pending)."""
    done = {(int(r["condition"]), int(r["repeat"])) for r in results}
    return [t for t in all_trials(plan) if t.key not in done]


def result_record(trial: Trial, result: dict, run_dir: str, duration_s: float, *, status: str | None = None,
                  part_success_override: bool | None = None, note: str = "") -> dict:
    part = result.get("part_success") if part_success_override is None else part_success_override
    physical = bool(result.get("physical_success"))
    st = status or result.get("status", "failure")
    return {
        "condition": trial.condition, "repeat": trial.repeat, "label": trial.spec.label,
        "object": trial.spec.object_name, "object_file": trial.spec.object_file, "task": trial.spec.task,
        "target": trial.spec.target, "seed": trial.seed, "status": st,
        "physical_success": physical, "part_success": part,
        "success": bool(physical and part is True) if st != "skipped" else False,
        "failure_reason": result.get("failure_reason"), "run_dir": run_dir,
        "selected_part": (result.get("selected_grasp") or {}).get("part"),
        "attempts": result.get("n_attempts", 0), "duration_s": round(duration_s, 1), "time_unix_s": time.time(),
        "note": note,
    }


# --- tables -------------------------------------------------------------------------------------------------------
@dataclass
class ConditionRow:
    condition: int
    label: str
    trials: int
    skipped: int
    physical: int
    part: int
    both: int

    def rate(self, n: int) -> float:
        return n / self.trials if self.trials else 0.0


def summarise(plan: TrialPlan | None, results: list[dict]) -> list[ConditionRow]:
    """Per condition: trials run (skipped ones apart), physical success, part success, both."""
    labels: dict[int, str] = {}
    if plan is not None:
        labels = {i: c.label for i, c in enumerate(plan.conditions)}
    for r in results:
        labels.setdefault(int(r["condition"]), r.get("label") or f"{r.get('object')}: {r.get('task')}")
    rows = []
    for ci in sorted(labels):
        rs = [r for r in results if int(r["condition"]) == ci]
        ran = [r for r in rs if r.get("status") != "skipped"]
        rows.append(ConditionRow(ci, labels[ci], len(ran), len(rs) - len(ran),
                                 sum(bool(r.get("physical_success")) for r in ran),
                                 sum(r.get("part_success") is True for r in ran),
                                 sum(bool(r.get("success")) for r in ran)))
    return rows


def _total(rows: list[ConditionRow]) -> ConditionRow:
    return ConditionRow(-1, "all conditions", sum(r.trials for r in rows), sum(r.skipped for r in rows),
                        sum(r.physical for r in rows), sum(r.part for r in rows), sum(r.both for r in rows))


def markdown_table(rows: list[ConditionRow]) -> str:
    head = "| # | condition | trials | physical success | part success | both |\n|---|---|---|---|---|---|\n"
    body = []
    for r in rows + [_total(rows)]:
        idx = "" if r.condition < 0 else str(r.condition)
        cells = [f"{n}/{r.trials} ({100 * r.rate(n):.0f} %)" for n in (r.physical, r.part, r.both)]
        skipped = f" (+{r.skipped} skipped)" if r.skipped else ""
        name = f"**{r.label}**" if r.condition < 0 else r.label
        body.append(f"| {idx} | {name} | {r.trials}{skipped} | " + " | ".join(cells) + " |")
    return head + "\n".join(body) + "\n"


def csv_table(rows: list[ConditionRow]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["condition", "label", "trials", "skipped", "physical_success", "part_success", "both",
                "physical_rate", "part_rate", "both_rate"])
    for r in rows + [_total(rows)]:
        w.writerow([r.condition if r.condition >= 0 else "all", r.label, r.trials, r.skipped, r.physical, r.part,
                    r.both, f"{r.rate(r.physical):.3f}", f"{r.rate(r.part):.3f}", f"{r.rate(r.both):.3f}"])
    return buf.getvalue()
