"""Layout of the reference cell, shared by the digital twin, the scan planner and the safety limits.

Frames: ``base`` is the UR controller's base frame (z up, mounted on the table top); the MuJoCo world frame
coincides with it. All values are metres / radians.
"""

from __future__ import annotations

# The table top is the plane z = 0 of the base frame (the robot stands on the table).
TABLE_TOP_Z_M = 0.0
# Table slab extents in the base frame (x_min, x_max, y_min, y_max) and thickness.
TABLE_EXTENT_XY_M = (-0.35, 1.05, -0.75, 0.75)
TABLE_THICKNESS_M = 0.04

# Where objects are placed: centre of the placement region and its half-size (x, y), yaw range.
OBJECT_REGION_CENTRE_XY_M = (0.45, 0.10)
OBJECT_REGION_HALF_SIZE_XY_M = (0.04, 0.04)
OBJECT_YAW_RANGE_RAD = (-3.14159, 3.14159)

# Workspace box for the TCP (x_min, x_max, y_min, y_max, z_min, z_max) used by the real-robot safety layer.
WORKSPACE_BOX_M = (0.10, 0.90, -0.55, 0.55, 0.005, 0.90)
