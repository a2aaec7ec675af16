"""RoboSeg: part-level semantic reconstruction and task-conditioned grasping.

The library has no command line and no behaviour tree: those live in ``roboseg_app`` and ``trees``.
Optional SDKs (ur-rtde, pyrealsense2, transformers, AnyGrasp) are imported lazily inside their backends,
so ``import roboseg`` works without them.
"""

__version__ = "0.1.0"
