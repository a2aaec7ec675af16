"""The evaluation plan (YAML): which objects and seeds, which mapper variants, which grasp/trial conditions, and
how the runtime profile is measured. ``roboseg_app/eval_plans/default.yaml`` and ``quick.yaml`` are the two
shipped plans; every key is documented in :class:`EvalPlan` and its sections.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from roboseg.config_base import Section
from roboseg.errors import ConfigError, UnknownObjectError
from roboseg.runtime.trials import Condition, TrialPlan

PLAN_DIR = Path(__file__).resolve().parent.parent / "eval_plans"
DEFAULT_PLAN = PLAN_DIR / "default.yaml"
QUICK_PLAN = PLAN_DIR / "quick.yaml"

PoseSourceName = Literal["kinematic", "odometry", "fused"]


class SegmentationPlan(Section):
    """Experiment 1: part IoU of the fused map vs the segmenter's own single-view mask IoU."""

    top_k: list[int] = Field([1, 3], min_length=1, description="voting slots per voxel compared side by side "
                                                               "(1 = last label wins) [-]")
    noise_levels: list[float] = Field([0.0, 1.0, 2.0, 4.0], min_length=1,
                                      description="multiples of the default simulated-segmenter noise (every rate "
                                                  "and pixel magnitude scaled, rates capped at 1); 1 = default [-]")

    @field_validator("top_k")
    @classmethod
    def _k(cls, v):
        if any(k < 1 or k > 8 for k in v):
            raise ValueError(f"top_k values must be in 1..8, got {v}")
        return list(dict.fromkeys(v))

    @field_validator("noise_levels")
    @classmethod
    def _levels(cls, v):
        if any(x < 0 for x in v):
            raise ValueError(f"noise levels must be >= 0, got {v}")
        return sorted(dict.fromkeys(float(x) for x in v))


class GeometryPlan(Section):
    """Experiment 2: geometry of the instance cloud per pose source, at the recorded and at larger hand-eye errors."""

    pose_sources: list[PoseSourceName] = Field(["kinematic", "odometry", "fused"], min_length=1,
                                               description="pose sources compared")
    extra_hand_eye_errors: list[tuple[float, float]] = Field(
        [(5.0, 1.0)], description="larger hand-eye calibration errors (translation mm, rotation deg) whose kinematic "
                                  "poses are re-derived from each recording's joint readings; the recorded error "
                                  "(sim.pose_error) is always evaluated too [mm, deg]")


class ProfilePlan(Section):
    """Experiment 5: per-component runtime on a dedicated scan, run alone after the other experiments."""

    enabled: bool = Field(True, description="measure the runtime profile")
    object: str = Field("mug", description="library object of the profile scan")
    seed: int = Field(0, description="seed of the profile scan")
    config: dict[str, Any] = Field(default_factory=dict,
                                      description="config overrides (key: value, as --set) of the profile scan and "
                                                  "its replays; the plan's top-level config does NOT apply here")
    frames: int = Field(150, ge=10, description="frames of the profile recording replayed (from its start) [-]")
    realtime_fps: float = Field(30.0, gt=0, description="camera rate of the live-paced replay [Hz]")
    realtime_pose_sources: list[PoseSourceName] = Field(["kinematic", "fused"], min_length=1,
                                                        description="pose sources replayed live")
    task: str = Field("lift the mug by its handle", description="task of the scan-end -> grasp-selected timing")
    growth_frames: int = Field(60, ge=5, description="frames replayed per voxel size / resolution point [-]")
    voxel_sizes_m: list[float] = Field([0.002, 0.003, 0.004, 0.006], min_length=1,
                                       description="TSDF voxel sizes of the growth curve (truncation = 4 voxels) [m]")
    resolution_scales: list[float] = Field([0.25, 0.5, 1.0], min_length=1,
                                           description="image scales of the resolution growth curve (1 = the "
                                                       "profile recording's resolution) [-]")
    render_frames: int = Field(8, ge=1, description="timed renders per resolution (after 2 warm-up renders) [-]")

    @field_validator("voxel_sizes_m")
    @classmethod
    def _voxels(cls, v):
        if any(x <= 0.0005 or x > 0.05 for x in v):
            raise ValueError(f"voxel sizes must be in (0.0005, 0.05] m, got {v}")
        return sorted(dict.fromkeys(v))

    @field_validator("resolution_scales")
    @classmethod
    def _scales(cls, v):
        if any(x <= 0 or x > 1 for x in v):
            raise ValueError(f"resolution scales must be in (0, 1], got {v}")
        return sorted(dict.fromkeys(v))


class TrialsPlan(Section):
    """Experiment 4: a trial series through the trial runner (``roboseg trials``), unattended in the twin."""

    enabled: bool = Field(True, description="run the trial series")
    config: dict[str, Any] | None = Field(None, description="config overrides of the trials (null: the plan's "
                                                               "top-level config)")
    plan: TrialPlan | None = Field(None, description="the trial plan (seed + conditions with repeats); null: the "
                                                     "plan's conditions, one repeat each")


class EvalPlan(Section):
    """Everything ``roboseg eval`` runs. Scans are recorded once per (object, seed) and replayed for every variant."""

    name: str = Field("eval", description="label of the plan in the report")
    description: str = Field("", description="one line for the report")
    objects: list[str] | Literal["all"] = Field("all", description="library objects scanned ('all' = the library)")
    seeds: list[int] = Field([0], min_length=1, description="scan seeds (placement, scan plan, noise) per object")
    config: dict[str, Any] = Field(default_factory=dict,
                                      description="config overrides (key: value, as --set) of the library scans, "
                                                  "their mapper replays and grasping")
    workers: int = Field(2, ge=1, le=8, description="recordings evaluated in parallel processes [-]")
    conditions: list[Condition] = Field(default_factory=list,
                                        description="object/task/target conditions of the grasp-indexing experiment "
                                                    "(repeats ignored; objects not scanned are skipped)")
    segmentation: SegmentationPlan = Field(default_factory=SegmentationPlan)
    geometry: GeometryPlan = Field(default_factory=GeometryPlan)
    trials: TrialsPlan = Field(default_factory=TrialsPlan)
    profile: ProfilePlan = Field(default_factory=ProfilePlan)

    @model_validator(mode="after")
    def _check(self):
        from roboseg.objects import list_objects

        valid = list_objects()
        for name in self.object_names + [self.profile.object]:
            if name not in valid:
                raise UnknownObjectError(name, valid)
        for c in self.conditions:
            if c.object_file is not None:
                raise ValueError(f"condition {c.label!r}: the evaluation scans library objects only (object: NAME)")
        return self

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, v):
        return list(dict.fromkeys(v))

    @property
    def object_names(self) -> list[str]:
        from roboseg.objects import list_objects

        return list_objects() if self.objects == "all" else list(dict.fromkeys(self.objects))

    def trial_plan(self) -> TrialPlan | None:
        if not self.trials.enabled:
            return None
        if self.trials.plan is not None:
            return self.trials.plan
        if not self.conditions:
            return None
        return TrialPlan(seed=0, conditions=[c.model_copy(update={"repeats": 1}) for c in self.conditions])


def overrides_list(config: dict[str, Any] | None) -> list[str]:
    """``{"scan.fps": 15}`` -> ``["scan.fps=15"]`` (values as YAML, the way ``--set`` parses them)."""
    out = []
    for k, v in (config or {}).items():
        out.append(f"{k}={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}")
    return out


def load_eval_plan(path: str | Path) -> EvalPlan:
    """Read and validate a plan; ConfigError naming the file and the bad key."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        shipped = ", ".join(sorted(x.name for x in PLAN_DIR.glob("*.yaml")))
        raise ConfigError(f"evaluation plan not found (shipped plans in {PLAN_DIR}: {shipped})", source=str(p)) \
            from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", source=str(p)) from None
    if not isinstance(data, dict):
        raise ConfigError("an evaluation plan is a mapping (objects, seeds, segmentation, geometry, ...)",
                          source=str(p))
    try:
        return EvalPlan.model_validate(data)
    except ValidationError as exc:
        msg = "; ".join(f"{'.'.join(str(x) for x in e['loc']) or '(top)'}: {e['msg']}" for e in exc.errors())
        raise ConfigError(msg, source=str(p)) from None
    except UnknownObjectError as exc:
        raise ConfigError(str(exc), source=str(p)) from None
