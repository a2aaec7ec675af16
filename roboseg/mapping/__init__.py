"""Online part-level mapping: TSDF geometry stream, keyframe semantic stream, top-K voxel voting, export.

Heavy modules (Open3D) are imported by the submodules that need them; ``roboseg.mapping.io`` is the stable
entry point for consumers of an exported map (``load_map``).
"""

from roboseg.mapping.io import InstanceInfo, MapData, load_map, write_map

__all__ = ["InstanceInfo", "MapData", "load_map", "write_map"]
