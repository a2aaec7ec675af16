"""Configuration of the online part-level mapper (root section ``mapper``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from roboseg.cell import OBJECT_REGION_CENTRE_XY_M, TABLE_TOP_Z_M
from roboseg.config_base import Section

PoseSource = Literal["kinematic", "odometry", "fused"]

# Default workspace crop: the object placement region with room for the largest library object.
_CROP_HALF_XY_M = 0.22
_CROP_Z_RANGE_M = (TABLE_TOP_Z_M - 0.02, TABLE_TOP_Z_M + 0.40)
DEFAULT_CROP_BOX_M = (OBJECT_REGION_CENTRE_XY_M[0] - _CROP_HALF_XY_M, OBJECT_REGION_CENTRE_XY_M[0] + _CROP_HALF_XY_M,
                      OBJECT_REGION_CENTRE_XY_M[1] - _CROP_HALF_XY_M, OBJECT_REGION_CENTRE_XY_M[1] + _CROP_HALF_XY_M,
                      *_CROP_Z_RANGE_M)


class TSDFConfig(Section):
    """Open3D tensor VoxelBlockGrid TSDF of the geometry stream."""

    voxel_size_m: float = Field(0.003, gt=0.0005, le=0.05, description="TSDF voxel edge [m]")
    truncation_m: float = Field(0.006, gt=0, description="signed-distance truncation (>= 2 voxels; thin walls "
                                                         "need it short: 12 mm made phantom surfaces on pot walls) "
                                                         "[m]")
    block_resolution: int = Field(4, ge=2, le=32, description="voxels per block edge (4: 12 mm blocks at 3 mm; "
                                                              "fewer idle voxels around the surface than 8) [-]")
    block_count: int = Field(40000, ge=100, description="initial block capacity of the hash map (grows on "
                                                        "demand) [-]")
    integration_scale: float = Field(0.5, gt=0.1, le=1.0, description="depth/colour scale fused into the TSDF "
                                                                      "(0.5: 320x240; a 640x480 pixel is ~0.6 mm "
                                                                      "at 0.35 m, well below a voxel) [-]")
    depth_min_m: float = Field(0.15, ge=0, description="closer depth is ignored [m]")
    depth_max_m: float = Field(1.0, gt=0, description="farther depth is ignored [m]")
    crop_box_m: tuple[float, float, float, float, float, float] = Field(
        DEFAULT_CROP_BOX_M, description="workspace box in the base frame (x_min, x_max, y_min, y_max, z_min, z_max): "
                                        "only blocks inside are integrated and only points inside vote [m]")
    extract_weight_threshold: float = Field(3.0, gt=0, description="min integrated weight of exported surface "
                                                                    "voxels (about: frames that saw them) [-]")

    @model_validator(mode="after")
    def _check(self):
        if self.truncation_m < 2 * self.voxel_size_m:
            raise ValueError(f"truncation_m ({self.truncation_m}) must be at least 2 voxels "
                             f"({2 * self.voxel_size_m})")
        if self.depth_max_m <= self.depth_min_m:
            raise ValueError(f"depth_max_m ({self.depth_max_m}) must exceed depth_min_m ({self.depth_min_m})")
        b = self.crop_box_m
        if not (b[0] < b[1] and b[2] < b[3] and b[4] < b[5]):
            raise ValueError(f"crop_box_m {b} must be (x_min < x_max, y_min < y_max, z_min < z_max)")
        return self


class OdometryConfig(Section):
    """RGB-D odometry of the geometry stream (pose sources ``odometry`` and ``fused``)."""

    scale: float = Field(0.25, gt=0.05, le=1.0, description="image scale the odometry runs at (0.25: 160x120) [-]")
    iterations: tuple[int, ...] = Field((4, 2), min_length=1, max_length=4,
                                        description="Gauss-Newton iterations per pyramid level, coarse to fine (the "
                                                    "finest level is the odometry image itself) [-]")
    method: Literal["hybrid", "point_to_plane", "intensity"] = Field(
        "point_to_plane", description="Open3D odometry loss: point_to_plane (depth only: immune to the arm's "
                                      "moving shadow), hybrid (depth + intensity) or intensity")
    reference_interval: int = Field(5, ge=1, description="frames between reference-frame updates (fewer chained "
                                                         "solves, less drift) [-]")
    solve_every: int = Field(2, ge=1, description="solve odometry on every n-th frame; in between, the last "
                                                  "correction follows the kinematic motion [-]")
    depth_outlier_m: float = Field(0.02, gt=0, description="depth association threshold [m]")
    depth_huber_m: float = Field(0.01, gt=0, description="Huber delta of the depth residual [m]")
    intensity_huber: float = Field(0.1, gt=0, description="Huber delta of the intensity residual [0..1 intensity]")
    min_fitness: float = Field(0.3, ge=0, le=1, description="min share of associated pixels to trust a result [-]")
    max_correction_m: float = Field(0.005, gt=0, description="gate: reject a pose that differs from the kinematic "
                                                             "prior by more than this translation [m]")
    max_correction_deg: float = Field(1.0, gt=0, description="gate: ... or by more than this rotation [deg]")
    refined_max_correction_m: float = Field(0.001, gt=0, description="once the hand-eye refinement has settled: "
                                                                     "an odometry pose farther from the refined "
                                                                     "prior is replaced by it (the prior is then "
                                                                     "good to about the per-view noise) [m]")
    refined_max_correction_deg: float = Field(0.2, gt=0, description="... rotation [deg]")
    anchor_gain: float = Field(0.2, ge=0, le=1, description="fused: share of the odometry-minus-kinematic "
                                                            "difference removed per frame, bounding drift [-]")


class HandEyeRefinementConfig(Section):
    """Online hand-eye refinement of the image-based pose sources (see ``roboseg.mapping.hand_eye``)."""

    enabled: bool = Field(True, description="pose sources odometry and fused: estimate the constant hand-eye "
                                            "correction from the scan's views and apply it (kinematic: never)")
    anchor_rotation_deg: float = Field(10.0, gt=0, description="a frame becomes an anchor view when its camera "
                                                               "orientation differs from every anchor by this [deg]")
    min_anchors: int = Field(3, ge=2, description="anchors before the first solve [-]")
    max_anchors: int = Field(20, ge=2, description="anchors kept (later frames add none) [-]")
    pair_neighbours: int = Field(8, ge=1, description="each anchor is paired with this many anchors closest in "
                                                      "orientation (the solve grows linearly with anchors) [-]")
    stride_px: int = Field(4, ge=1, description="pixel stride of an anchor's back-projection at 640 px image width "
                                                "(scaled with the width) [px]")
    downsample_m: float = Field(0.002, gt=0, description="voxel downsampling of an anchor cloud [m]")
    normal_radius_m: float = Field(0.008, gt=0, description="normal estimation radius [m]")
    min_anchor_points: int = Field(500, ge=10, description="fewer workspace points: the frame is no anchor [-]")
    points_per_anchor: int = Field(400, ge=10, description="residual points an anchor contributes per pair [-]")
    pair_max_rotation_deg: float = Field(75.0, gt=0, le=180, description="views farther apart in orientation "
                                                                         "share too little surface to pair [deg]")
    association_m: tuple[float, ...] = Field((0.006, 0.004, 0.003), min_length=1,
                                             description="nearest-neighbour association distance per level, "
                                                         "coarse to fine [m]")
    iterations_per_level: int = Field(2, ge=1, description="Gauss-Newton iterations per association level [-]")
    iterations_after_settle: int = Field(2, ge=1, description="iterations of a solve once settled (warm start, "
                                                              "finest association only) [-]")
    huber_m: float = Field(0.001, gt=0, description="Huber delta of the point-to-plane residual [m]")
    anchor_pose_sd_m: float = Field(2.5e-4, gt=0, description="expected pose noise of one view at the camera "
                                                            "(encoders, timing), absorbed per anchor [m]")
    anchor_pose_sd_deg: float = Field(0.05, gt=0, description="... its rotation [deg]")
    prior_sd_m: float = Field(0.003, gt=0, description="expected hand-eye calibration error (prior of the "
                                                       "correction: unobserved directions stay at zero) [m]")
    prior_sd_deg: float = Field(0.5, gt=0, description="... its rotation [deg]")
    settle_sd_m: float = Field(7e-4, gt=0, description="apply once the translation sd (marginal, per axis) is "
                                                       "below this [m]")
    settle_sd_deg: float = Field(0.08, gt=0, description="... and the rotation sd below this [deg]")
    settle_change_m: float = Field(5e-4, gt=0, description="... and the estimate moved less than this since the "
                                                           "previous anchor [m]")
    settle_change_deg: float = Field(0.08, gt=0, description="... and turned less than this [deg]")
    max_correction_m: float = Field(0.01, gt=0, description="a larger correction is refused (recalibrate) [m]")
    max_correction_deg: float = Field(2.0, gt=0, description="a larger rotation correction is refused [deg]")
    hold_max_frames: int = Field(150, ge=0, description="frames held back (not fused) until the correction "
                                                        "settles; when full they are fused uncorrected "
                                                        "(~2.5 MB each at 640x480) [-]")
    seed: int = Field(0, description="seed of the residual point sampling [-]")


class KeyframeConfig(Section):
    """When the semantic stream runs: every ``interval_frames`` frames, or sooner after enough motion."""

    interval_frames: int = Field(10, ge=1, description="tau: frames between keyframes [-]")
    motion_translation_m: float = Field(0.05, gt=0, description="camera travel that forces a keyframe [m]")
    motion_rotation_deg: float = Field(15.0, gt=0, description="camera rotation that forces a keyframe [deg]")
    queue_size: int = Field(3, ge=1, description="keyframes waiting for the segmenter; the oldest is dropped [-]")


class VotingConfig(Section):
    """Top-K voxel voting (see ``roboseg.mapping.voting`` for the exact rules)."""

    top_k: int = Field(3, ge=1, le=8, description="(instance, count) slots per voxel; 1 = last label wins [-]")
    min_overlap: float = Field(0.2, gt=0, le=1, description="share of a mask's voxels an existing same-part "
                                                            "instance must win to absorb the mask [-]")
    min_mask_pixels: int = Field(30, ge=1, description="smaller masks are ignored [px]")
    min_score: float = Field(0.3, ge=0, le=1, description="masks with a lower segmenter score are ignored [-]")
    pixel_stride: int = Field(2, ge=1, description="vote with every n-th mask pixel per axis (voxels stay covered "
                                                   "when a voxel spans several pixels) [px]")
    background_votes: bool = Field(True, description="valid pixels outside every mask vote 'background', so "
                                                     "mask bleed onto other surfaces is outvoted")
    background_margin_px: int = Field(24, ge=1, description="background votes come from pixels at most this far "
                                                            "from a mask [px]")
    min_instance_voxels: int = Field(30, ge=0, description="instances winning fewer voxels are dropped at export [-]")
    min_instance_fraction: float = Field(0.2, ge=0, le=1, description="instances winning fewer voxels than this "
                                                                      "share of the largest instance of the same "
                                                                      "part are dropped at export (leftovers of "
                                                                      "confusions) [-]")
    label_search_radius_m: float = Field(0.006, ge=0, description="export: a surface point whose voxel has no "
                                                                  "votes takes the label of the nearest voted "
                                                                  "voxel within this distance (0 = off) [m]")


class MapperConfig(Section):
    """The online part-level mapper: geometry stream, semantic stream, voting, service limits."""

    pose_source: PoseSource = Field("kinematic", description="camera pose of the geometry stream: 'kinematic' "
                                                             "(FK x hand-eye), 'odometry', or 'fused'")
    tsdf: TSDFConfig = Field(default_factory=TSDFConfig)
    odometry: OdometryConfig = Field(default_factory=OdometryConfig)
    hand_eye: HandEyeRefinementConfig = Field(default_factory=HandEyeRefinementConfig)
    keyframes: KeyframeConfig = Field(default_factory=KeyframeConfig)
    voting: VotingConfig = Field(default_factory=VotingConfig)
    frame_queue_size: int = Field(90, ge=1, description="frames waiting for the geometry stream; beyond, the "
                                                        "oldest is dropped and counted [-]")
    min_valid_depth_fraction: float = Field(0.01, ge=0, le=1, description="frames with less valid depth are "
                                                                          "skipped [-]")
    stop_timeout_s: float = Field(2.0, gt=0, description="stop() waits at most this long for each stream [s]")
    table_margin_m: float = Field(0.004, ge=0, description="points this close above the table top are table [m]")
