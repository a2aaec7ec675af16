from roboseg.geometry.transforms import Transform, rotation_angle, rpy_to_matrix, look_at

__all__ = ["Transform", "rotation_angle", "rpy_to_matrix", "look_at"]
