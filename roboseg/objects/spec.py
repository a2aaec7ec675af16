"""Part-labelled object descriptions.

An object is a set of named functional parts; each part is a union of convex pieces, so the simulator collides
with the true (possibly concave) shape and the ground-truth surface carries a part id per point.

Object frame: origin at the centre of the object's footprint on the table, z up; metres, kilograms.
Part names are self-contained ("mug handle", not "handle"); two instances of one part share a name
(the double-handle pot has two parts named "pot handle"), and are told apart by their part index.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

PieceKind = Literal["box", "cylinder", "capsule", "sphere", "ellipsoid", "mesh"]


@dataclass(frozen=True)
class ConvexPiece:
    """One convex collision/visual piece, in MuJoCo's size convention.

    box: half-extents (x, y, z); cylinder / capsule: (radius, half-length) along the piece's local z;
    sphere: (radius,); ellipsoid: radii (x, y, z); mesh: ``vertices`` (N, 3) of a convex hull in the piece frame.
    pos (m) and quat (w, x, y, z) place the piece in the object frame.
    """

    kind: PieceKind
    size: tuple[float, ...] = ()
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    vertices: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self):
        expected = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1, "ellipsoid": 3, "mesh": 0}
        if self.kind not in expected:
            raise ValueError(f"unknown piece kind {self.kind!r}; valid: {', '.join(expected)}")
        if self.kind == "mesh":
            if self.vertices is None or np.asarray(self.vertices).shape[0] < 4:
                raise ValueError("a mesh piece needs at least 4 vertices")
        elif len(self.size) != expected[self.kind] or min(self.size) <= 0:
            raise ValueError(f"{self.kind} piece needs {expected[self.kind]} positive sizes, got {self.size}")


@dataclass(frozen=True)
class PartSpec:
    """A named functional part: its pieces, mass (kg), sliding friction coefficient and display colour."""

    name: str
    pieces: tuple[ConvexPiece, ...]
    mass_kg: float
    friction: float = 0.8
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    graspable: bool = True  # a parallel gripper (85 mm stroke) can physically take this part

    def __post_init__(self):
        if not self.name.strip():
            raise ValueError("a part needs a name")
        if not self.pieces:
            raise ValueError(f"part {self.name!r} has no pieces")
        if self.mass_kg <= 0:
            raise ValueError(f"part {self.name!r}: mass must be positive, got {self.mass_kg} kg")
        if self.friction <= 0:
            raise ValueError(f"part {self.name!r}: friction must be positive, got {self.friction}")


@dataclass(frozen=True)
class ObjectSpec:
    """A part-labelled object. ``parts`` order defines the part index used in label images and ground truth."""

    name: str
    parts: tuple[PartSpec, ...]
    description: str = ""
    source: str = "library"  # "library" or the path of a loaded mesh file

    def __post_init__(self):
        if not self.parts:
            raise ValueError(f"object {self.name!r} has no parts")

    @property
    def part_names(self) -> list[str]:
        """Part names in index order (may repeat for several instances of one part)."""
        return [p.name for p in self.parts]

    @property
    def unique_part_names(self) -> list[str]:
        return list(dict.fromkeys(self.part_names))

    @property
    def mass_kg(self) -> float:
        return float(sum(p.mass_kg for p in self.parts))

    def part_indices(self, name: str) -> list[int]:
        return [i for i, p in enumerate(self.parts) if p.name == name]
