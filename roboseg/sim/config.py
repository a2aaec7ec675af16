"""Configuration of the MuJoCo digital twin and of the (simulated) wrist camera.

Two root sections come from here:

- ``sim`` (:class:`SimConfig`): physics (timestep, control substeps, servo gains), gripper, contact, rendering
  and lighting, and the kinematic pose error (``sim.pose_error``) of the simulated robot.
- ``camera`` (:class:`CameraConfig`): the colour/depth intrinsics shared by every camera backend
  (``camera.intrinsics``) and the simulated depth-sensor noise (``camera.depth_noise``).
"""

from __future__ import annotations

from pydantic import Field, model_validator

from roboseg.camera.intrinsics import D435I_COLOR_640x480, CameraIntrinsics
from roboseg.config_base import Section

# D435i stereo baseline (left-right IR imagers).
D435I_BASELINE_M = 0.050
# Intel's specified subpixel RMS of the D4xx stereo matcher.
D435I_SUBPIXEL_RMS_PX = 0.08


class IntrinsicsConfig(Section):
    """Pinhole intrinsics of the (depth-aligned) colour stream, optical frame x right, y down, z forward."""

    width: int = Field(D435I_COLOR_640x480.width, gt=0, description="image width [px]")
    height: int = Field(D435I_COLOR_640x480.height, gt=0, description="image height [px]")
    fx: float = Field(D435I_COLOR_640x480.fx, gt=0, description="focal length along x [px]")
    fy: float = Field(D435I_COLOR_640x480.fy, gt=0, description="focal length along y [px]")
    cx: float = Field(D435I_COLOR_640x480.cx, description="principal point x, pixel-centre convention [px]")
    cy: float = Field(D435I_COLOR_640x480.cy, description="principal point y, pixel-centre convention [px]")

    def to_intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)


class DepthNoiseConfig(Section):
    """Stereo depth-sensor model applied to the simulator's exact depth.

    Axial noise sigma_z = sigma_disparity_px * z^2 / (fx * baseline_m) (metres, z in metres, fx in pixels),
    then quantisation to ``quantisation_m``. Pixels are invalidated (depth 0) at depth discontinuities, at
    grazing incidence, outside [min_range_m, max_range_m], and at random with ``dropout_rate``.
    """

    enabled: bool = Field(True, description="apply the noise model; false gives the renderer's exact depth")
    baseline_m: float = Field(D435I_BASELINE_M, gt=0, description="stereo baseline [m]")
    sigma_disparity_px: float = Field(D435I_SUBPIXEL_RMS_PX, ge=0,
                                      description="disparity noise standard deviation (subpixel RMS) [px]")
    quantisation_m: float = Field(0.001, ge=0, description="depth quantisation step (0 = none) [m]")
    discontinuity_threshold_m: float = Field(
        0.02, gt=0, description="a pixel whose 4-neighbour depth differs by more than this is invalid [m]")
    grazing_angle_deg: float = Field(
        78.0, gt=0, le=90, description="pixels whose surface normal is further than this from the view ray "
                                       "are invalid [deg]")
    min_range_m: float = Field(0.2, ge=0, description="closest measurable depth (D435i ~0.2 m at 640x480) [m]")
    max_range_m: float = Field(3.0, gt=0, description="farthest reported depth [m]")
    dropout_rate: float = Field(0.005, ge=0, lt=1, description="fraction of valid pixels randomly dropped [-]")

    @model_validator(mode="after")
    def _ranges(self):
        if self.max_range_m <= self.min_range_m:
            raise ValueError(f"max_range_m ({self.max_range_m}) must exceed min_range_m ({self.min_range_m})")
        return self


class CameraConfig(Section):
    """The wrist RGB-D camera: intrinsics (all backends) and the simulated depth noise."""

    intrinsics: IntrinsicsConfig = Field(default_factory=IntrinsicsConfig,
                                         description="colour/aligned-depth intrinsics [px]")
    fps: float = Field(30.0, gt=0, description="frame rate of the stream [Hz]")
    depth_noise: DepthNoiseConfig = Field(default_factory=DepthNoiseConfig,
                                          description="simulated stereo depth noise (sim backend only)")


class PoseErrorConfig(Section):
    """Kinematic camera-pose error of the simulated robot: what FK x hand-eye gets wrong.

    Joint readings get fresh Gaussian noise per read; the hand-eye error is one rigid offset drawn once per
    run from the seed (a random direction with exactly the configured magnitudes), applied to the believed
    flange -> camera transform while the simulated camera stays at the configured mount.
    """

    enabled: bool = Field(True, description="apply encoder noise and the hand-eye error")
    joint_noise_std_rad: float = Field(1e-4, ge=0, description="joint-encoder noise standard deviation [rad]")
    hand_eye_translation_mm: float = Field(1.5, ge=0, description="hand-eye calibration translation error [mm]")
    hand_eye_rotation_deg: float = Field(0.3, ge=0, description="hand-eye calibration rotation error [deg]")


class SimConfig(Section):
    """Physics, control, gripper, contact and rendering of the MuJoCo digital twin."""

    timestep_s: float = Field(0.002, gt=0, le=0.01, description="physics timestep [s]")
    control_substeps: int = Field(2, ge=1, description="physics steps per arm control period [-]")
    arm_kp: tuple[float, float, float, float, float, float] = Field(
        (4000.0, 4000.0, 3000.0, 800.0, 800.0, 500.0), description="joint servo stiffness [N m/rad]")
    arm_damping_ratio: float = Field(1.0, gt=0, description="joint servo damping relative to critical [-]")
    arm_armature: tuple[float, float, float, float, float, float] = Field(
        (0.4, 0.4, 0.25, 0.05, 0.05, 0.05), description="reflected rotor inertia per joint [kg m^2]")
    arm_max_torque: tuple[float, float, float, float, float, float] = Field(
        (150.0, 150.0, 150.0, 28.0, 28.0, 28.0), description="joint torque limits (URDF efforts) [N m]")
    gripper_force_n: float = Field(60.0, gt=0, le=235.0, description="default closing force limit [N]")
    gripper_speed_mps: float = Field(0.08, gt=0, le=0.15, description="default finger opening speed [m/s]")
    gripper_kp: float = Field(3000.0, gt=0, description="gripper width servo stiffness [N/m]")
    pad_friction: float = Field(1.5, gt=0, description="finger-pad sliding friction coefficient [-]")
    pad_torsional_friction: float = Field(0.02, ge=0, description="finger-pad torsional friction [m]")
    contact_timeconst_s: float = Field(0.01, gt=0, description="contact solref time constant (>= 2 timesteps) [s]")
    settle_time_s: float = Field(0.6, ge=0, description="physics time to let the object settle at reset [s]")
    render_scale: float = Field(1.0, gt=0, le=1.0,
                                description="fraction of the camera resolution the twin renders (0.25: 160x120) [-]")
    shadows: bool = Field(True, description="render shadows of the overhead light")
    ambient: float = Field(0.35, ge=0, le=1, description="ambient light intensity [-]")
    light_diffuse: float = Field(0.6, ge=0, le=1, description="overhead light diffuse intensity [-]")
    headlight: float = Field(0.25, ge=0, le=1, description="camera headlight diffuse intensity [-]")
    pose_error: PoseErrorConfig = Field(default_factory=PoseErrorConfig,
                                        description="kinematic pose error of the simulated robot")

    @model_validator(mode="after")
    def _stable_contacts(self):
        if self.contact_timeconst_s < 2 * self.timestep_s:
            raise ValueError(f"contact_timeconst_s ({self.contact_timeconst_s}) must be at least twice "
                             f"timestep_s ({self.timestep_s}) or contacts become unstable")
        return self

    @property
    def control_period_s(self) -> float:
        return self.timestep_s * self.control_substeps
