"""On-disk format of an exported part-labelled map, with its writer and loader.

A map folder holds:

- ``cloud.ply``: every reconstructed surface point in the robot base frame (m, float64 x/y/z), its colour
  (uchar red/green/blue) and an ``int instance_id`` property (-1 = unlabelled).
- ``instances.json``: ``{"instances": [{"id", "part", "votes", "voxels"}, ...], ...}``: the instance table
  (instance id -> part name, total votes cast for it, number of voxels it wins).
- ``instance_cloud.ply``: the labelled points only, with the table top dropped (same properties).

``load_map(dir)`` is the stable entry point for every consumer (grasp indexing, metrics, reports).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.errors import MapLoadError
from roboseg.jsonutil import json_default

log = logging.getLogger(__name__)

CLOUD_FILE = "cloud.ply"
INSTANCE_CLOUD_FILE = "instance_cloud.ply"
INSTANCES_FILE = "instances.json"
UNLABELLED = -1
# Points within this height above the table top belong to the table (TSDF surface noise is ~1 voxel).
DEFAULT_TABLE_MARGIN_M = 0.004
FORMAT_VERSION = 1


@dataclass(frozen=True)
class InstanceInfo:
    """One part instance of the map: ``votes`` = votes cast for it, ``voxels`` = voxels whose label it is."""

    id: int
    part: str
    votes: int
    voxels: int

    def to_dict(self) -> dict:
        return {"id": int(self.id), "part": self.part, "votes": int(self.votes), "voxels": int(self.voxels)}


@dataclass
class MapData:
    """A part-labelled point cloud in the base frame.

    points: (N, 3) float64 m, base frame. colours: (N, 3) uint8 RGB. instance_ids: (N,) int32, -1 unlabelled.
    instances: instance id -> InstanceInfo. meta: free-form provenance (pose source, counts, ...).
    """

    points: np.ndarray
    colours: np.ndarray
    instance_ids: np.ndarray
    instances: dict[int, InstanceInfo] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        n = len(self.points)
        self.colours = np.asarray(self.colours, dtype=np.uint8).reshape(-1, 3)
        self.instance_ids = np.asarray(self.instance_ids, dtype=np.int32).reshape(-1)
        if len(self.colours) != n or len(self.instance_ids) != n:
            raise ValueError(f"map arrays disagree: {n} points, {len(self.colours)} colours, "
                             f"{len(self.instance_ids)} instance ids")

    def __len__(self) -> int:
        return len(self.points)

    @property
    def labelled_mask(self) -> np.ndarray:
        return self.instance_ids != UNLABELLED

    def part_of(self, instance_ids: np.ndarray | None = None) -> np.ndarray:
        """Part name per point (or per given instance id); '' for unlabelled / unknown ids. Object array."""
        ids = self.instance_ids if instance_ids is None else np.asarray(instance_ids)
        names = {i: info.part for i, info in self.instances.items()}
        return np.array([names.get(int(i), "") for i in ids], dtype=object)

    def part_names(self) -> list[str]:
        """Distinct part names of the instance table, in instance-id order."""
        return list(dict.fromkeys(self.instances[i].part for i in sorted(self.instances)))

    def instances_of(self, part: str) -> list[int]:
        return sorted(i for i, info in self.instances.items() if info.part == part)

    def subset(self, keep: np.ndarray) -> "MapData":
        keep = np.asarray(keep)
        return MapData(self.points[keep], self.colours[keep], self.instance_ids[keep], dict(self.instances),
                       dict(self.meta))

    def instance_cloud(self, table_top_z_m: float = TABLE_TOP_Z_M,
                       table_margin_m: float = DEFAULT_TABLE_MARGIN_M) -> "MapData":
        """Labelled points only, without the table top (points at most ``table_margin_m`` above it)."""
        keep = self.labelled_mask & (self.points[:, 2] > table_top_z_m + table_margin_m)
        return self.subset(keep)


def _to_pointcloud(data: MapData):
    import open3d as o3d

    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor(np.ascontiguousarray(data.points, dtype=np.float64))
    pc.point.colors = o3d.core.Tensor(np.ascontiguousarray(data.colours, dtype=np.uint8))
    pc.point.instance_id = o3d.core.Tensor(np.ascontiguousarray(data.instance_ids.reshape(-1, 1), dtype=np.int32))
    return pc


def _write_ply(path: Path, data: MapData) -> None:
    import open3d as o3d

    if len(data) == 0:
        # Open3D refuses to write an empty cloud; an empty map is still a valid (if useless) map.
        header = ("ply\nformat ascii 1.0\ncomment RoboSeg empty map\nelement vertex 0\nproperty double x\n"
                  "property double y\nproperty double z\nproperty uchar red\nproperty uchar green\n"
                  "property uchar blue\nproperty int instance_id\nend_header\n")
        path.write_text(header)
        return
    if not o3d.t.io.write_point_cloud(str(path), _to_pointcloud(data)):
        raise OSError(f"Open3D could not write {path}")


def write_map(out_dir: str | Path, data: MapData, *, table_top_z_m: float = TABLE_TOP_Z_M,
              table_margin_m: float = DEFAULT_TABLE_MARGIN_M) -> dict[str, Path]:
    """Write ``cloud.ply``, ``instance_cloud.ply`` and ``instances.json`` into ``out_dir`` (created).

    Returns the written paths by role (``cloud``, ``instance_cloud``, ``instances``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    unknown = set(np.unique(data.instance_ids).tolist()) - set(data.instances) - {UNLABELLED}
    if unknown:
        raise ValueError(f"points carry instance ids missing from the instance table: {sorted(unknown)}")
    paths = {"cloud": out / CLOUD_FILE, "instance_cloud": out / INSTANCE_CLOUD_FILE,
             "instances": out / INSTANCES_FILE}
    _write_ply(paths["cloud"], data)
    inst = data.instance_cloud(table_top_z_m, table_margin_m)
    _write_ply(paths["instance_cloud"], inst)
    table = {
        "format_version": FORMAT_VERSION,
        "frame": "base",
        "units": "m",
        "unlabelled_id": UNLABELLED,
        "table_top_z_m": table_top_z_m,
        "table_margin_m": table_margin_m,
        "num_points": len(data),
        "num_labelled_points": int(np.count_nonzero(data.labelled_mask)),
        "instances": [data.instances[i].to_dict() for i in sorted(data.instances)],
        "meta": data.meta,
    }
    paths["instances"].write_text(json.dumps(table, indent=2, default=json_default))
    log.info("wrote map to %s: %d points, %d labelled, %d instances", out, len(data),
             table["num_labelled_points"], len(data.instances))
    return paths


def _read_ply(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import open3d as o3d

    text_head = path.read_bytes()[:512]
    if b"element vertex 0\n" in text_head:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros(0, np.int32)
    pc = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in pc.point or pc.point.positions.shape[0] == 0:
        raise MapLoadError(str(path), "no points could be read (not a PLY point cloud?)")
    pts = pc.point.positions.numpy().astype(np.float64)
    if "colors" in pc.point:
        col = pc.point.colors.numpy()
        if col.dtype != np.uint8:  # float colours in [0, 1]
            col = np.clip(np.round(col * 255.0), 0, 255).astype(np.uint8)
    else:
        col = np.zeros((len(pts), 3), np.uint8)
    if "instance_id" not in pc.point:
        raise MapLoadError(str(path), "the cloud has no 'instance_id' property; was it written by RoboSeg's mapper?")
    ids = pc.point.instance_id.numpy().reshape(-1).astype(np.int32)
    return pts, col, ids


def load_map(map_dir: str | Path, *, instance_cloud: bool = False) -> MapData:
    """Read a map folder written by :func:`write_map`.

    instance_cloud: read ``instance_cloud.ply`` (labelled points, table dropped) instead of ``cloud.ply``.
    Raises MapLoadError naming the missing or malformed file.
    """
    d = Path(map_dir)
    if not d.is_dir():
        raise MapLoadError(str(d), "not a folder; pass the output folder of `roboseg map`")
    ply = d / (INSTANCE_CLOUD_FILE if instance_cloud else CLOUD_FILE)
    table_path = d / INSTANCES_FILE
    for p in (ply, table_path):
        if not p.exists():
            raise MapLoadError(str(d), f"missing {p.name}")
    try:
        table = json.loads(table_path.read_text())
        instances = {int(e["id"]): InstanceInfo(int(e["id"]), str(e["part"]), int(e["votes"]), int(e["voxels"]))
                     for e in table["instances"]}
    except (ValueError, KeyError, TypeError) as exc:
        raise MapLoadError(str(table_path), f"malformed instance table: {exc}") from None
    pts, col, ids = _read_ply(ply)
    data = MapData(pts, col, ids, instances, dict(table.get("meta", {})))
    unknown = set(np.unique(ids).tolist()) - set(instances) - {UNLABELLED}
    if unknown:
        raise MapLoadError(str(d), f"{ply.name} has instance ids missing from {INSTANCES_FILE}: {sorted(unknown)}")
    return data
