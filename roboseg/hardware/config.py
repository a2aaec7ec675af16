"""Config section ``hardware``: how to reach the real UR5, Robotiq gripper and RealSense camera."""

from __future__ import annotations

from pydantic import Field

from roboseg.config_base import Section
from roboseg.hardware.robotiq import DEFAULT_PORT
from roboseg.hardware.ur_rtde_arm import DEFAULT_GAIN, DEFAULT_LOOKAHEAD_S


class HardwareConfig(Section):
    """Network addresses and stream settings of the real cell (used with the ``real`` profile)."""

    ur_host: str = Field("192.168.1.10", description="UR controller IP address or host name")
    rtde_frequency_hz: float = Field(-1.0, description="RTDE frequency; -1 = the controller's own (500 Hz "
                                                       "e-Series, 125 Hz CB3) [Hz]")
    servo_lookahead_s: float = Field(DEFAULT_LOOKAHEAD_S, ge=0.03, le=0.2, description="servoJ lookahead time [s]")
    servo_gain: float = Field(DEFAULT_GAIN, ge=100, le=2000, description="servoJ proportional gain [-]")
    gripper_host: str | None = Field(None, description="host of the Robotiq URCap socket; default ur_host")
    gripper_port: int = Field(DEFAULT_PORT, description="Robotiq URCap socket port")
    gripper_open_position: int = Field(0, ge=0, le=255, description="Robotiq position register fully open [-]")
    gripper_closed_position: int = Field(255, ge=0, le=255, description="Robotiq position register fully closed [-]")
    camera_serial: str | None = Field(None, description="RealSense serial number; default the first camera found")
    camera_recording: str | None = Field(None, description="play this .bag/.db3 recording instead of a live camera")
    joint_poll_hz: float = Field(125.0, gt=0, description="rate joint states are sampled for frame poses [Hz]")
