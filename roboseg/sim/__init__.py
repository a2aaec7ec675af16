"""The MuJoCo digital twin of the cell: scene, physics, rendering, sensor noise and simulated devices.

``DigitalTwin`` (``roboseg.sim.twin``) owns the physics; ``roboseg.sim.devices`` wraps it as Arm, Gripper and
Camera. MuJoCo is imported lazily inside those modules, so importing this package stays cheap.
"""

from roboseg.sim.config import CameraConfig, DepthNoiseConfig, IntrinsicsConfig, PoseErrorConfig, SimConfig

__all__ = ["CameraConfig", "DepthNoiseConfig", "IntrinsicsConfig", "PoseErrorConfig", "SimConfig"]
