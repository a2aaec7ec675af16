"""Config section ``run``: the bounds and timeouts of one task run (the behaviour tree's retries and fallbacks)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from roboseg.cell import OBJECT_REGION_CENTRE_XY_M
from roboseg.config_base import Section

# Height above the table of the default scan target on the real cell (a typical object's middle) [m].
DEFAULT_TARGET_HEIGHT_M = 0.06


class RescanConfig(Section):
    """Extra viewpoints around a weakly covered part (closer than the main scan, all around it)."""

    n_views: int = Field(6, ge=2, le=32, description="viewpoints per rescan [-]")
    distance_min_m: float = Field(0.26, gt=0.15, description="closest camera-to-part distance [m]")
    distance_max_m: float = Field(0.32, gt=0.15, description="farthest camera-to-part distance [m]")
    elevation_min_deg: float = Field(30.0, ge=5.0, le=89.0, description="lowest view elevation [deg]")
    elevation_max_deg: float = Field(75.0, ge=5.0, le=89.0, description="highest view elevation [deg]")
    azimuth_span_deg: float = Field(330.0, gt=0.0, le=360.0, description="azimuth range around the part [deg]")
    rings: int = Field(2, ge=1, le=4, description="elevation rings [-]")
    min_reachable_fraction: float = Field(0.3, gt=0.0, le=1.0,
                                          description="fail the rescan when fewer views are reachable [-]")

    @model_validator(mode="after")
    def _ranges(self):
        if self.distance_min_m > self.distance_max_m:
            raise ValueError(f"distance_min_m ({self.distance_min_m}) > distance_max_m ({self.distance_max_m})")
        if self.elevation_min_deg > self.elevation_max_deg:
            raise ValueError(f"elevation_min_deg ({self.elevation_min_deg}) > elevation_max_deg "
                             f"({self.elevation_max_deg})")
        return self


class RunConfig(Section):
    """One task run: how the tree ticks, what it retries, how long it waits."""

    tick_period_s: float = Field(0.05, gt=0.0, le=2.0, description="time between two ticks of the tree [s]")
    scan_target: Literal["object", "fixed"] = Field(
        "object", description="where the scan looks: 'object' = the twin's object centre (simulation only), "
                              "'fixed' = scan_target_m (the real cell's placement spot)")
    scan_target_m: tuple[float, float, float] = Field(
        (*OBJECT_REGION_CENTRE_XY_M, DEFAULT_TARGET_HEIGHT_M),
        description="scan target in the base frame when scan_target is 'fixed' [m]")
    object_parts_as_fallback: bool = Field(
        True, description="when perception.discovery.fallback_parts is empty, fall back to the part names of the "
                          "object description given with --object / --object-file")
    drain_timeout_s: float = Field(120.0, gt=0.0, description="longest wait for the mapper's semantic queue to "
                                                               "drain after a scan [s]")
    coverage_min_points: int = Field(150, ge=1, description="labelled map points a target part needs before "
                                                            "grasping; fewer -> rescan around it [-]")
    max_coverage_rescans: int = Field(2, ge=0, description="rescans for a weakly covered target part [-]")
    rescan: RescanConfig = Field(default_factory=RescanConfig)
    max_odometry_bad_share: float = Field(
        0.5, gt=0.0, le=1.0, description="with an odometry or fused pose source: when more than this share of "
                                         "frames had their odometry rejected or failed, the tree scans again with "
                                         "kinematic poses [-]")
    proposer_fallback: str | None = Field("antipodal", description="proposer used when grasp.proposer fails "
                                                                   "(null = none)")
    max_plan_attempts: int = Field(15, ge=1, description="target candidates whose motion planning is tried, per "
                                                         "grasp round [-]")
    max_lift_attempts: int = Field(3, ge=1, description="executed grasps (lift attempts) per grasp round [-]")
    rescan_after_failures: bool = Field(True, description="after a grasp round fails, rescan around the target "
                                                          "once and run one more round")
    stage_timeout_s: float = Field(900.0, gt=0.0, description="longest any single background stage may run [s]")
    return_home: bool = Field(True, description="move the arm back home at the end of the run")
    settle_after_stop_s: float = Field(0.5, ge=0.0, description="after a stop, hold the arm this long before the "
                                                                "run folder is closed [s]")
    record_ticks: bool = Field(True, description="write ticks.jsonl (every tick's statuses and feedback)")
    live_tree_picture: bool = Field(True, description="keep tree_live.svg (the tree coloured by status) up to date "
                                                      "while the run ticks")
    reuse_map: str | None = Field(
        None, description="skip the scan and grasp on this map folder, exported by an earlier run of the same object "
                          "and seed (debugging the grasp stages); a reused map cannot be extended, so coverage "
                          "rescans and the round-2 rescan are off")
