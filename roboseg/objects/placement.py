"""Random, seeded placement of an object on the table inside the cell's object region."""

from __future__ import annotations

import logging

import numpy as np

from roboseg.cell import (OBJECT_REGION_CENTRE_XY_M, OBJECT_REGION_HALF_SIZE_XY_M, OBJECT_YAW_RANGE_RAD,
                          TABLE_EXTENT_XY_M, TABLE_TOP_Z_M)
from roboseg.geometry.transforms import Transform
from roboseg.objects.geometry import footprint_radius
from roboseg.objects.spec import ObjectSpec

log = logging.getLogger(__name__)


def random_placement(spec: ObjectSpec, rng: np.random.Generator | int | None = None) -> Transform:
    """``T_base_obj``: the object standing on the table top at a uniformly random position in the cell's object
    region and a uniformly random yaw (rad) in its yaw range. Deterministic for a seed or a seeded generator.

    Raises ``ValueError`` if the object's footprint could leave the table at some position of the region.
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    cx, cy = OBJECT_REGION_CENTRE_XY_M
    hx, hy = OBJECT_REGION_HALF_SIZE_XY_M
    radius = footprint_radius(spec)
    x_min, x_max, y_min, y_max = TABLE_EXTENT_XY_M
    if cx - hx - radius < x_min or cx + hx + radius > x_max or cy - hy - radius < y_min or cy + hy + radius > y_max:
        raise ValueError(f"object {spec.name!r} (footprint radius {radius:.3f} m) does not fit on the table "
                         f"everywhere in the placement region")
    x = rng.uniform(cx - hx, cx + hx)
    y = rng.uniform(cy - hy, cy + hy)
    yaw = rng.uniform(*OBJECT_YAW_RANGE_RAD)
    c, s = np.cos(yaw), np.sin(yaw)
    T = Transform.from_rt([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], [x, y, TABLE_TOP_Z_M], "base", "obj")
    log.debug("placed %s at x=%.3f y=%.3f m, yaw=%.3f rad", spec.name, x, y, yaw)
    return T


__all__ = ["random_placement"]
