"""Scan configuration: where the viewpoints are and how the arm moves between them."""

from __future__ import annotations

from pydantic import Field, model_validator

from roboseg.config_base import Section


class ScanConfig(Section):
    n_views: int = Field(12, ge=2, le=64, description="number of viewpoints on the spherical cap [-]")
    distance_min_m: float = Field(0.30, gt=0.15, description="closest camera-to-object-centre distance [m]")
    distance_max_m: float = Field(0.40, gt=0.15, description="farthest camera-to-object-centre distance [m]")
    elevation_min_deg: float = Field(40.0, ge=5.0, le=89.0, description="lowest view elevation above the table [deg]")
    elevation_max_deg: float = Field(70.0, ge=5.0, le=89.0, description="highest view elevation above the table [deg]")
    azimuth_span_deg: float = Field(300.0, gt=0.0, le=360.0,
                                    description="azimuth range covered around the object, centred on the robot side [deg]")
    rings: int = Field(2, ge=1, le=6, description="number of elevation rings the viewpoints are spread over [-]")
    camera_rolls_deg: tuple[float, ...] = Field((0.0, 90.0, -90.0, 180.0),
                                                description="rolls about the optical axis tried per view [deg]")
    min_reachable_fraction: float = Field(0.6, gt=0.0, le=1.0,
                                          description="fail when fewer than this share of views is reachable [-]")
    fps: float = Field(30.0, gt=0.0, le=120.0, description="camera frame rate during the scan [Hz]")
    speed_scale: float = Field(0.3, gt=0.0, le=1.0, description="share of the joint limits the scan moves at [-]")
    link_clearance_m: float = Field(0.05, ge=0.0, description="min height of wrist/elbow origins above the table [m]")

    @model_validator(mode="after")
    def _ranges(self):
        if self.distance_min_m > self.distance_max_m:
            raise ValueError(f"distance_min_m ({self.distance_min_m}) > distance_max_m ({self.distance_max_m})")
        if self.elevation_min_deg > self.elevation_max_deg:
            raise ValueError(f"elevation_min_deg ({self.elevation_min_deg}) > elevation_max_deg "
                             f"({self.elevation_max_deg})")
        return self
