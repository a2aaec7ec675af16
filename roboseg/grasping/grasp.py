"""The 6-DoF parallel-jaw grasp and its frame conventions.

Grasp frame (GraspNet / AnyGrasp axes), child frame ``grasp`` of ``T_base_grasp``:
  * x: approach direction (from the palm towards the object),
  * y: closing direction (the line along which the fingers move),
  * z: finger height (x cross y),
  * origin: between the two fingertips (the middle of the fingertip segment).

The closing region, the box between the fingers that decides which part a grasp lands on, is, in the grasp frame,
``x in [-depth_m, 0]``, ``|y| <= width_m / 2``, ``|z| <= height_m / 2``. The contact line (where the fingers meet
the object) lies in the middle of it, at ``x = -depth_m / 2``.

GraspNet itself places its origin on the contact line and the fingertips ``depth`` ahead of it; the AnyGrasp
adapter converts (origin += depth * x, ``depth_m`` = 2 * depth), so both proposers share this one convention.

Gripper TCP frame (``tcp``, the child of ``RobotConfig.tcp_offset``, as the twin and the motion planner use it):
z = approach, x = closing direction, y = z cross x; origin at the centre of the finger pads, which sits
``tcp_behind_fingertips_m`` (default ``TCP_BEHIND_FINGERTIPS_M``, half the twin's 36 mm pad) behind the
fingertips along the approach. ``grasp_to_tcp`` below is the one place that relates the two frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from roboseg.geometry.transforms import Transform

GRASP_FRAME = "grasp"
TCP_FRAME = "tcp"
BASE_FRAME = "base"

# TCP axes written in the grasp frame: x_tcp = y_grasp (closing), y_tcp = z_grasp, z_tcp = x_grasp (approach).
_R_GRASP_TCP = np.array([[0.0, 0.0, 1.0],
                         [1.0, 0.0, 0.0],
                         [0.0, 1.0, 0.0]])
# The TCP (pad centre) lies this far behind the fingertips, along the approach [m] (simulated 2F-85: 36 mm pads).
TCP_BEHIND_FINGERTIPS_M = 0.018


def grasp_to_tcp(tcp_behind_fingertips_m: float = TCP_BEHIND_FINGERTIPS_M) -> Transform:
    """``T_grasp_tcp``: the gripper TCP frame in the grasp frame (module docstring)."""
    return Transform.from_rt(_R_GRASP_TCP, (-tcp_behind_fingertips_m, 0.0, 0.0), GRASP_FRAME, TCP_FRAME)


# Turning a parallel-jaw grasp half a turn about its approach axis gives the same grasp (fingers swapped).
_R_FLIP = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Grasp:
    """A parallel-jaw grasp candidate.

    T_base_grasp: pose of the grasp frame (module docstring) in the base frame.
    width_m: finger opening before closing = width of the closing region [m].
    depth_m: closing-region depth along the approach, from the fingertips back [m].
    height_m: closing-region extent along the grasp z axis (finger height) [m].
    score: the proposer's quality, higher is better (antipodal: [0, 1]; AnyGrasp: its own score).
    source: proposer name ("antipodal", "anygrasp").
    part: name of the part the grasp lands on, None while unassigned or unknown.
    instance_id: map instance the grasp lands on, None while unassigned or unknown.
    part_share: share of the closing-region points held by that instance [-], None while unassigned.
    """

    T_base_grasp: Transform
    width_m: float
    depth_m: float
    height_m: float
    score: float
    source: str
    part: str | None = None
    instance_id: int | None = None
    part_share: float | None = None
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        T = self.T_base_grasp
        if T.parent != BASE_FRAME or T.child != GRASP_FRAME:
            raise ValueError(f"T_base_grasp must map {GRASP_FRAME!r} into {BASE_FRAME!r}, got {T.name}")
        for name in ("width_m", "depth_m", "height_m"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"grasp {name} must be a non-negative length in metres, got {v}")

    # --- geometry ----------------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        """Point between the fingertips, base frame [m]."""
        return self.T_base_grasp.translation

    @property
    def approach(self) -> np.ndarray:
        """Unit approach direction in the base frame."""
        return self.T_base_grasp.rotation[:, 0]

    @property
    def closing_axis(self) -> np.ndarray:
        return self.T_base_grasp.rotation[:, 1]

    @property
    def contact_centre(self) -> np.ndarray:
        """Middle of the closing region (on the contact line), base frame [m]."""
        return self.position - self.approach * (self.depth_m / 2.0)

    def closing_region(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners of the closing region in the grasp frame [m]."""
        lo = np.array([-self.depth_m, -self.width_m / 2.0, -self.height_m / 2.0])
        hi = np.array([0.0, self.width_m / 2.0, self.height_m / 2.0])
        return lo, hi

    def tcp_pose(self, tcp_behind_fingertips_m: float = TCP_BEHIND_FINGERTIPS_M) -> Transform:
        """``T_base_tcp``: where the gripper TCP must go to execute this grasp."""
        return self.T_base_grasp @ grasp_to_tcp(tcp_behind_fingertips_m)

    def pregrasp_tcp_pose(self, standoff_m: float,
                          tcp_behind_fingertips_m: float = TCP_BEHIND_FINGERTIPS_M) -> Transform:
        """TCP pose ``standoff_m`` back along the approach, for a straight final approach."""
        m = self.tcp_pose(tcp_behind_fingertips_m).matrix.copy()
        m[:3, 3] -= self.approach * standoff_m
        return Transform(m, BASE_FRAME, TCP_FRAME)

    def flipped(self) -> "Grasp":
        """The same grasp turned half a turn about its approach axis (fingers swapped)."""
        m = self.T_base_grasp.matrix.copy()
        m[:3, :3] = m[:3, :3] @ _R_FLIP
        return replace(self, T_base_grasp=Transform(m, BASE_FRAME, GRASP_FRAME))

    # --- serialisation -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"T_base_grasp": self.T_base_grasp.to_list(), "width_m": float(self.width_m),
                "depth_m": float(self.depth_m), "height_m": float(self.height_m), "score": float(self.score),
                "source": self.source, "part": self.part, "instance_id": self.instance_id,
                "part_share": None if self.part_share is None else float(self.part_share)}

    @classmethod
    def from_dict(cls, d: dict) -> "Grasp":
        return cls(Transform(np.array(d["T_base_grasp"], dtype=np.float64), BASE_FRAME, GRASP_FRAME),
                   float(d["width_m"]), float(d["depth_m"]), float(d["height_m"]), float(d["score"]),
                   d.get("source", "?"), d.get("part"), d.get("instance_id"), d.get("part_share"))


def grasp_from_tcp(T_base_tcp: Transform, *, width_m: float, depth_m: float, height_m: float, score: float = 0.0,
                   source: str = "tcp", tcp_behind_fingertips_m: float = TCP_BEHIND_FINGERTIPS_M) -> Grasp:
    """The grasp whose TCP pose is ``T_base_tcp`` (inverse of ``Grasp.tcp_pose``)."""
    T = T_base_tcp.renamed(BASE_FRAME, TCP_FRAME) @ grasp_to_tcp(tcp_behind_fingertips_m).inverse()
    return Grasp(T, width_m, depth_m, height_m, score, source)


def grasp_matrices(grasps: list[Grasp]) -> np.ndarray:
    """(M, 4, 4) poses ``T_base_grasp`` of a list of grasps."""
    if not grasps:
        return np.zeros((0, 4, 4))
    return np.stack([g.T_base_grasp.matrix for g in grasps])


def frame_from_axes(approach, closing, origin) -> np.ndarray:
    """(..., 4, 4) grasp poses from approach (x) and closing (y) directions and origins (base frame).

    The closing axis is made orthogonal to the approach; both are normalised.
    """
    x = np.asarray(approach, dtype=np.float64)
    y = np.asarray(closing, dtype=np.float64)
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = y - np.sum(y * x, axis=-1, keepdims=True) * x
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    z = np.cross(x, y)
    shape = x.shape[:-1]
    m = np.zeros(shape + (4, 4))
    m[..., :3, 0], m[..., :3, 1], m[..., :3, 2] = x, y, z
    m[..., :3, 3] = np.asarray(origin, dtype=np.float64)
    m[..., 3, 3] = 1.0
    return m
