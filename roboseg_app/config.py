"""Configuration: typed sections from the library, assembled into one root, loaded from YAML.

Precedence: defaults < profile (``sim`` by default, ``real`` for the real cell) < user files (``--config``)
< command-line overrides (``--set section.key=value``). Every error names the key and the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError

from roboseg.config_base import Section
from roboseg.errors import ConfigError
from roboseg.grasping.config import GraspConfig
from roboseg.hardware.config import HardwareConfig
from roboseg.mapping.config import MapperConfig
from roboseg.motion.config import MotionConfig
from roboseg.perception.config import PerceptionConfig
from roboseg.robot.config import RobotConfig
from roboseg.runtime.config import RunConfig
from roboseg.scan.config import ScanConfig
from roboseg.sim.config import CameraConfig, SimConfig

PROFILE_DIR = Path(__file__).parent / "profiles"


class RoboSegConfig(Section):
    """Root of the configuration. Each section documents its own fields with units."""

    profile: str = Field("sim", description="which cell this config drives: 'sim' (MuJoCo twin) or 'real'")
    seed: int = Field(0, description="seed of every random generator in a simulated run")
    robot: RobotConfig = Field(default_factory=RobotConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    scan: ScanConfig = Field(default_factory=ScanConfig)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    perception: PerceptionConfig = Field(default_factory=PerceptionConfig)
    grasp: GraspConfig = Field(default_factory=GraspConfig)
    motion: MotionConfig = Field(default_factory=MotionConfig)
    hardware: HardwareConfig = Field(default_factory=HardwareConfig)
    run: RunConfig = Field(default_factory=RunConfig)
    mapper: MapperConfig = Field(default_factory=MapperConfig)


def _deep_merge(base: dict, update: dict) -> dict:
    out = dict(base)
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except FileNotFoundError:
        raise ConfigError("file not found", source=str(path)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", source=str(path)) from None
    if not isinstance(data, dict):
        raise ConfigError("top level must be a mapping of sections", source=str(path))
    return data


def parse_override(text: str) -> dict:
    """``a.b.c=value`` -> ``{"a": {"b": {"c": value}}}`` with the value parsed as YAML (numbers, lists, bools)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like section.key=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"override {text!r} has an empty key")
    try:
        value: Any = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    out: dict = {}
    node = out
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _format_validation_error(exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        lines.append(f"{loc}: {err['msg']} (got {err.get('input')!r})")
    return "; ".join(lines)


def load_config(profile: str | None = None, files: list[str | Path] = (), overrides: list[str] = (),
                extra: dict | None = None) -> RoboSegConfig:
    """Build the config from defaults, a profile, YAML files, a dict (e.g. from CLI flags) and ``key=value`` overrides."""
    data: dict = {}
    sources: list[str] = ["defaults"]
    if profile:
        path = PROFILE_DIR / f"{profile}.yaml"
        if not path.exists():
            valid = sorted(p.stem for p in PROFILE_DIR.glob("*.yaml"))
            raise ConfigError(f"unknown profile {profile!r}; valid: {', '.join(valid)}")
        data = _deep_merge(data, _read_yaml(path))
        sources.append(str(path))
    for f in files:
        data = _deep_merge(data, _read_yaml(Path(f)))
        sources.append(str(f))
    if extra:
        data = _deep_merge(data, extra)
    for o in overrides:
        data = _deep_merge(data, parse_override(o))
        sources.append(f"--set {o}")
    try:
        return RoboSegConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc), source=" < ".join(sources)) from None


def config_from_args(args, extra: dict | None = None) -> RoboSegConfig:
    """The config for a parsed command line (``--config`` files and ``--set`` overrides)."""
    return load_config(getattr(args, "profile", None) or "sim", getattr(args, "config", []) or [],
                       getattr(args, "overrides", []) or [], extra)


def dump_config(cfg: RoboSegConfig, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False))
