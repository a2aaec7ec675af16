"""Rigid transforms with named frames.

``Transform(matrix, parent="base", child="cam")`` is ``T_base_cam``: it maps coordinates expressed in the
child frame (camera) into the parent frame (base). Composition checks that frames chain:
``T_base_flange @ T_flange_cam -> T_base_cam``. Translations are metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from roboseg.errors import FrameMismatchError


def _as_matrix(m) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"a rigid transform is a 4x4 matrix, got shape {m.shape}")
    return m


@dataclass(frozen=True)
class Transform:
    """An SE(3) transform ``T_parent_child`` (4x4, metres)."""

    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    parent: str = "?"
    child: str = "?"

    def __post_init__(self):
        m = _as_matrix(self.matrix).copy()
        m.setflags(write=False)
        object.__setattr__(self, "matrix", m)

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def identity(cls, parent: str = "?", child: str = "?") -> "Transform":
        return cls(np.eye(4), parent, child)

    @classmethod
    def from_rt(cls, rotation, translation, parent: str = "?", child: str = "?") -> "Transform":
        m = np.eye(4)
        m[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        m[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
        return cls(m, parent, child)

    @classmethod
    def from_xyz_rpy(cls, xyz, rpy, parent: str = "?", child: str = "?") -> "Transform":
        """From a translation (m) and roll-pitch-yaw (rad, URDF convention: R = Rz(y) Ry(p) Rx(r))."""
        return cls.from_rt(rpy_to_matrix(rpy), xyz, parent, child)

    @classmethod
    def from_xyz_quat(cls, xyz, quat_wxyz, parent: str = "?", child: str = "?") -> "Transform":
        w, x, y, z = quat_wxyz
        return cls.from_rt(Rotation.from_quat([x, y, z, w]).as_matrix(), xyz, parent, child)

    @classmethod
    def from_rotvec(cls, rotvec, translation=(0.0, 0.0, 0.0), parent: str = "?", child: str = "?") -> "Transform":
        return cls.from_rt(Rotation.from_rotvec(rotvec).as_matrix(), translation, parent, child)

    # --- accessors ------------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[:3, 3]

    @property
    def name(self) -> str:
        return f"T_{self.parent}_{self.child}"

    def quat_wxyz(self) -> np.ndarray:
        x, y, z, w = Rotation.from_matrix(self.rotation).as_quat()
        return np.array([w, x, y, z])

    def rpy(self) -> np.ndarray:
        """Roll-pitch-yaw (rad), URDF convention."""
        return Rotation.from_matrix(self.rotation).as_euler("xyz")

    # --- algebra --------------------------------------------------------------------------------
    def __matmul__(self, other: "Transform") -> "Transform":
        if not isinstance(other, Transform):
            return NotImplemented
        if "?" not in (self.child, other.parent) and self.child != other.parent:
            raise FrameMismatchError(self.name, other.name)
        return Transform(self.matrix @ other.matrix, self.parent, other.child)

    def inverse(self) -> "Transform":
        r = self.rotation
        m = np.eye(4)
        m[:3, :3] = r.T
        m[:3, 3] = -r.T @ self.translation
        return Transform(m, self.child, self.parent)

    def apply(self, points) -> np.ndarray:
        """Map points (N, 3) or (3,) from the child frame into the parent frame."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.rotation.T + self.translation

    def apply_vector(self, vectors) -> np.ndarray:
        """Rotate direction vectors (N, 3) or (3,) from the child frame into the parent frame."""
        return np.asarray(vectors, dtype=np.float64) @ self.rotation.T

    def renamed(self, parent: str | None = None, child: str | None = None) -> "Transform":
        return Transform(self.matrix, parent or self.parent, child or self.child)

    def distance(self, other: "Transform") -> tuple[float, float]:
        """(translation error m, rotation error rad) between two transforms."""
        dt = float(np.linalg.norm(self.translation - other.translation))
        return dt, rotation_angle(self.rotation.T @ other.rotation)

    # --- serialisation --------------------------------------------------------------------------
    def to_list(self) -> list[list[float]]:
        return [[float(v) for v in row] for row in self.matrix]

    def to_dict(self) -> dict:
        return {"parent": self.parent, "child": self.child, "matrix": self.to_list()}

    @classmethod
    def from_dict(cls, d: dict) -> "Transform":
        return cls(np.array(d["matrix"], dtype=np.float64), d.get("parent", "?"), d.get("child", "?"))

    def __repr__(self) -> str:
        t = np.round(self.translation, 4).tolist()
        rpy = np.round(self.rpy(), 4).tolist()
        return f"Transform({self.name}, xyz={t}, rpy={rpy})"

    def __eq__(self, other) -> bool:
        return (isinstance(other, Transform) and self.parent == other.parent and self.child == other.child
                and np.allclose(self.matrix, other.matrix))

    __hash__ = None  # type: ignore[assignment]


def rpy_to_matrix(rpy) -> np.ndarray:
    r, p, y = (float(v) for v in rpy)
    return Rotation.from_euler("xyz", [r, p, y]).as_matrix()


def rotation_angle(r: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    c = (np.trace(np.asarray(r)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def look_at(eye, target, up=(0.0, 0.0, 1.0), parent: str = "base", child: str = "cam") -> Transform:
    """Camera pose in the optical convention (x right, y down, z forward) looking from ``eye`` at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    norm = np.linalg.norm(z)
    if norm < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z /= norm
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(up, z)) > 0.999:  # looking straight along up: pick another reference
        up = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(-up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Transform.from_rt(np.column_stack([x, y, z]), eye, parent, child)
