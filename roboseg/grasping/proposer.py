"""Grasp proposer interface and the registry that picks a backend by name.

A proposer takes a cloud in the base frame and returns candidates, best first, in the convention of
``roboseg.grasping.grasp``. Backends: ``antipodal`` (built in, the default) and ``anygrasp`` (AnyGrasp SDK,
imported lazily inside its backend).
"""

from __future__ import annotations

import abc

import numpy as np

from roboseg.errors import UnknownBackendError
from roboseg.grasping.config import GraspConfig
from roboseg.grasping.grasp import Grasp


def check_points(points, colours=None, normals=None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Validate a cloud: (N, 3) finite metres; colours (N, 3) uint8 or float in [0, 1]; normals (N, 3)."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array in metres, got shape {pts.shape}")
    finite = np.all(np.isfinite(pts), axis=1)
    out = [pts]
    for name, arr in (("colours", colours), ("normals", normals)):
        if arr is None:
            out.append(None)
            continue
        a = np.asarray(arr)
        if a.shape != pts.shape:
            raise ValueError(f"{name} must have the shape of points {pts.shape}, got {a.shape}")
        out.append(a)
    if not finite.all():
        out = [None if a is None else a[finite] for a in out]
    return out[0], out[1], out[2]


class GraspProposer(abc.ABC):
    """Proposes 6-DoF parallel-jaw grasps on a cloud (base frame, metres)."""

    name: str = "?"

    def __init__(self, cfg: GraspConfig | None = None):
        self.cfg = cfg or GraspConfig()

    @abc.abstractmethod
    def propose(self, points, colours=None, *, normals=None, rng: np.random.Generator | None = None) -> list[Grasp]:
        """Candidates on the cloud, best score first.

        points: (N, 3) base frame [m]; colours: (N, 3) uint8 (optional); normals: (N, 3) unit (optional, estimated
        otherwise); rng: random generator (default: one seeded from ``cfg.seed``). An empty cloud gives [].
        """


def proposer_names() -> list[str]:
    return ["antipodal", "anygrasp"]


def make_proposer(name: str | None = None, cfg: GraspConfig | None = None) -> GraspProposer:
    """The proposer backend ``name`` (default: ``cfg.proposer``)."""
    cfg = cfg or GraspConfig()
    name = name or cfg.proposer
    if name == "antipodal":
        from roboseg.grasping.antipodal import AntipodalProposer

        return AntipodalProposer(cfg)
    if name == "anygrasp":
        from roboseg.grasping.anygrasp import AnyGraspProposer

        return AnyGraspProposer(cfg)
    raise UnknownBackendError(name, proposer_names())
