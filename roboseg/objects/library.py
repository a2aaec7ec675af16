"""The digital twin's object library: nine household objects with named functional parts.

Every object is built from convex pieces (MuJoCo primitives or convex meshes) so the simulator collides with its
real, possibly concave shape: a mug's cup is a ring of wall boxes on a bottom disc, a handle loop is a chain of
capsules with flat-ended cylinders where it meets a wall (so nothing pokes into a cavity). Dimensions (m), masses
(kg) and friction coefficients are those of typical real objects. Each object is re-centred so its frame origin is
the centre of its footprint (axis-aligned, in the object frame) with its lowest point at z = 0; long tools (hammer,
knife, screwdriver) lie flat in their resting pose, their handles along +x.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Sequence

import numpy as np

from roboseg.errors import UnknownObjectError
from roboseg.objects.geometry import bounds
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec

log = logging.getLogger(__name__)

# Sliding friction coefficients of the materials (against rubber-like gripper pads / a wooden table).
FRICTION_CERAMIC = 0.6
FRICTION_STEEL = 0.5
FRICTION_PLASTIC = 0.6
FRICTION_WOOD = 0.7
FRICTION_RUBBER_GRIP = 0.9

# Tessellation of convex-mesh frusta and prisms (sides).
FRUSTUM_SECTIONS = 24


# --------------------------------------------------------------------------------------------------
# piece builders (object-frame coordinates before re-centring)
# --------------------------------------------------------------------------------------------------
def _quat_z_to(direction) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) rotating the +z axis onto ``direction``."""
    v = np.asarray(direction, dtype=np.float64)
    v = v / np.linalg.norm(v)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, v))
    if c < -1.0 + 1e-12:
        return (0.0, 1.0, 0.0, 0.0)
    axis = np.cross(z, v)
    q = np.array([1.0 + c, *axis])
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in q)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))


def _segment(a, b, radius: float, kind: str = "capsule") -> ConvexPiece:
    """A capsule or cylinder of ``radius`` whose axis runs from point a to point b."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    half = float(np.linalg.norm(b - a)) / 2.0
    return ConvexPiece(kind, (radius, half), tuple(float(x) for x in (a + b) / 2.0), _quat_z_to(b - a))


def _tube_chain(points: Sequence, radius: float, flat_ends: bool = True) -> list[ConvexPiece]:
    """A bent tube through ``points``: capsules (smooth joints), the first/last segment cylinders if ``flat_ends``
    so the tube ends flush inside the wall it is attached to instead of poking a hemisphere through it."""
    pts = [np.asarray(p, dtype=np.float64) for p in points]
    pieces = []
    for k in range(len(pts) - 1):
        end = flat_ends and k in (0, len(pts) - 2)
        pieces.append(_segment(pts[k], pts[k + 1], radius, "cylinder" if end else "capsule"))
    return pieces


def _mesh(vertices) -> ConvexPiece:
    """A convex mesh piece from object-frame vertices (piece frame at their centroid, axes aligned)."""
    v = np.asarray(vertices, dtype=np.float64)
    c = v.mean(axis=0)
    local = v - c
    local.setflags(write=False)
    return ConvexPiece("mesh", (), tuple(float(x) for x in c), (1.0, 0.0, 0.0, 0.0), local)


def _circle(centre, axis, radius: float, n: int = FRUSTUM_SECTIONS) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.asarray(centre) + radius * (np.outer(np.cos(t), u) + np.outer(np.sin(t), w))


def _frustum(a, b, radius_a: float, radius_b: float, n: int = FRUSTUM_SECTIONS) -> ConvexPiece:
    """A truncated cone (convex mesh) from point a (radius_a) to point b (radius_b)."""
    axis = np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)
    return _mesh(np.vstack([_circle(a, axis, radius_a, n), _circle(b, axis, radius_b, n)]))


def _ring_wall(r_out: float, thickness: float, z0: float, z1: float, n: int,
               centre=(0.0, 0.0)) -> list[ConvexPiece]:
    """A vertical cylindrical wall as ``n`` boxes whose outer faces form a regular n-gon of apothem ``r_out``.

    Box k faces the direction k·2π/n (box 0 faces +x); neighbours meet at the outer polygon corners and overlap
    on the inside, so the ring is closed.
    """
    half_w = r_out * np.tan(np.pi / n)
    r_c = r_out - thickness / 2.0
    pieces = []
    for k in range(n):
        phi = 2.0 * np.pi * k / n
        pos = (centre[0] + r_c * np.cos(phi), centre[1] + r_c * np.sin(phi), (z0 + z1) / 2.0)
        pieces.append(ConvexPiece("box", (thickness / 2.0, half_w, (z1 - z0) / 2.0), pos, _yaw_quat(phi)))
    return pieces


def _disc(radius: float, z0: float, z1: float, centre=(0.0, 0.0)) -> ConvexPiece:
    return ConvexPiece("cylinder", (radius, (z1 - z0) / 2.0), (centre[0], centre[1], (z0 + z1) / 2.0))


def _recentred(name: str, parts: list[PartSpec], description: str) -> ObjectSpec:
    """Shift every piece so the footprint (xy bounding box) centre is the origin and the lowest point is z = 0."""
    raw = ObjectSpec(name, tuple(parts), description)
    b = bounds(raw)
    shift = np.array([-(b[0, 0] + b[1, 0]) / 2.0, -(b[0, 1] + b[1, 1]) / 2.0, -b[0, 2]])
    new_parts = []
    for part in parts:
        pieces = tuple(ConvexPiece(pc.kind, pc.size, tuple(float(x) for x in np.asarray(pc.pos) + shift),
                                   pc.quat, pc.vertices) for pc in part.pieces)
        new_parts.append(PartSpec(part.name, pieces, part.mass_kg, part.friction, part.rgba, part.graspable))
    return ObjectSpec(name, tuple(new_parts), description, "library")


# --------------------------------------------------------------------------------------------------
# objects
# --------------------------------------------------------------------------------------------------
def _mug() -> ObjectSpec:
    r_out, wall, h, bottom = 0.041, 0.006, 0.095, 0.007  # 82 mm ceramic mug, 6 mm wall
    body = _ring_wall(r_out, wall, 0.0, h, 20) + [_disc(r_out - wall / 2.0, 0.0, bottom)]
    x0 = r_out - wall / 2.0  # handle ends sit in the middle of the wall (box 0 faces +x)
    handle = _tube_chain([(x0, 0, 0.078), (r_out + 0.018, 0, 0.081), (r_out + 0.031, 0, 0.066),
                          (r_out + 0.031, 0, 0.036), (r_out + 0.018, 0, 0.022), (x0, 0, 0.025)], radius=0.0055)
    return _recentred("mug", [
        PartSpec("mug body", tuple(body), 0.30, FRICTION_CERAMIC, (0.93, 0.93, 0.88, 1.0), graspable=True),
        PartSpec("mug handle", tuple(handle), 0.04, FRICTION_CERAMIC, (0.20, 0.45, 0.80, 1.0)),
    ], "ceramic coffee mug, 82 mm diameter, 95 mm tall, D-shaped handle")


def _side_loop(r_mid: float, r_out: float, direction: float, z: float, reach: float, half_span: float,
               radius: float) -> list[ConvexPiece]:
    """A horizontal U-shaped loop handle sticking out of a cylindrical wall towards ``direction`` (rad).

    Each end starts with a short cylinder along the wall's normal, its flat end in the middle of the wall
    (``r_mid``), so the handle neither pokes into the pot nor leaves a gap.
    """
    c, s = np.cos(direction), np.sin(direction)

    def at(radial: float, tangential: float, dz: float = 0.0):
        return (radial * c - tangential * s, radial * s + tangential * c, z + dz)

    ends = []
    for sign in (-1.0, 1.0):
        u = np.array([np.sqrt(r_mid ** 2 - half_span ** 2), sign * half_span]) / r_mid  # wall normal (radial)
        stub = r_out + radius  # the stub leaves the wall before the loop bends
        ends.append((at(*(r_mid * u)), at(*(stub * u))))
    return _tube_chain([ends[0][0], ends[0][1], at(r_out + reach, -half_span * 0.8, 0.004),
                        at(r_out + reach, half_span * 0.8, 0.004), ends[1][1], ends[1][0]], radius)


def _big_pot() -> ObjectSpec:
    r_out, wall, h, bottom = 0.110, 0.004, 0.130, 0.005  # 22 cm stock pot, ~4.5 l
    body = _ring_wall(r_out, wall, 0.0, h, 24) + [_disc(r_out - wall / 2.0, 0.0, bottom)]
    r_mid = r_out - wall / 2.0
    handles = [_side_loop(r_mid, r_out, d, h - 0.018, reach=0.032, half_span=0.030, radius=0.006)
               for d in (0.0, np.pi)]
    steel = (0.72, 0.74, 0.78, 1.0)
    return _recentred("big_pot", [
        PartSpec("big pot body", tuple(body), 1.30, FRICTION_STEEL, steel, graspable=False),
        PartSpec("big pot side handle", tuple(handles[0]), 0.08, FRICTION_STEEL, (0.15, 0.15, 0.15, 1.0)),
        PartSpec("big pot side handle", tuple(handles[1]), 0.08, FRICTION_STEEL, (0.35, 0.20, 0.10, 1.0)),
    ], "stainless stock pot, 22 cm diameter, 13 cm tall, two loop side handles")


def _double_handle_pot() -> ObjectSpec:
    r_out, wall, h, bottom = 0.090, 0.004, 0.100, 0.005  # 18 cm casserole, ~2.4 l
    body = _ring_wall(r_out, wall, 0.0, h, 20) + [_disc(r_out - wall / 2.0, 0.0, bottom)]
    r_mid = r_out - wall / 2.0
    handles = [_side_loop(r_mid, r_out, d, h - 0.022, reach=0.028, half_span=0.038, radius=0.0065)
               for d in (0.0, np.pi)]
    return _recentred("double_handle_pot", [
        PartSpec("pot body", tuple(body), 0.90, FRICTION_STEEL, (0.60, 0.12, 0.12, 1.0), graspable=False),
        PartSpec("pot handle", tuple(handles[0]), 0.06, FRICTION_STEEL, (0.10, 0.10, 0.10, 1.0)),
        PartSpec("pot handle", tuple(handles[1]), 0.06, FRICTION_STEEL, (0.25, 0.25, 0.30, 1.0)),
    ], "enamelled casserole, 18 cm diameter, 10 cm tall, two identical side handles")


def _octagon_loft(x0: float, x1: float, half_y0: float, half_z0: float, half_y1: float, half_z1: float,
                  zc0: float, zc1: float, chamfer: float = 0.3) -> ConvexPiece:
    """A convex bar along x with a chamfered-rectangle (octagon) cross-section tapering from x0 to x1."""
    verts = []
    for x, hy, hz, zc in ((x0, half_y0, half_z0, zc0), (x1, half_y1, half_z1, zc1)):
        cy, cz = hy * (1 - chamfer), hz * (1 - chamfer)
        for y, z in ((hy, cz), (cy, hz), (-cy, hz), (-hy, cz), (-hy, -cz), (-cy, -hz), (cy, -hz), (hy, -cz)):
            verts.append((x, y, zc + z))
    return _mesh(verts)


def _hammer() -> ObjectSpec:
    # Lies on its side: head axis along y, handle along +x. Head centre height = its half-thickness.
    zc = 0.0145
    head = [
        ConvexPiece("box", (0.016, 0.016, zc), (0.0, 0.0, zc)),                     # eye block
        _segment((0.0, 0.014, zc), (0.0, 0.046, zc), zc, "cylinder"),                # striking face
        _mesh([(x, y, z) for (x, y) in ((-0.014, -0.014), (0.014, -0.014), (0.004, -0.078), (0.012, -0.078))
               for z in (0.0, 2 * zc)]),                                               # claw, bent towards the handle
    ]
    # The grip flares: its end rests on the table, the neck leaves ~6 mm clearance under the handle.
    handle = [_octagon_loft(0.0, 0.27, 0.010, 0.0085, 0.0155, zc, zc, zc)]
    return _recentred("hammer", [
        PartSpec("hammer handle", tuple(handle), 0.16, FRICTION_WOOD, (0.85, 0.10, 0.10, 1.0)),
        PartSpec("hammer head", tuple(head), 0.45, FRICTION_STEEL, (0.30, 0.30, 0.33, 1.0)),
    ], "16 oz claw hammer lying on its side, 29 cm long, red handle")


def _kitchen_knife() -> ObjectSpec:
    # Lies on its side: blade plane horizontal, handle 18 mm thick on the table, blade tip touching the table.
    handle_len, hz, hy = 0.115, 0.009, 0.0115
    # A wide flat underside and the spine near the handle's top keep the centre of mass well inside the support
    # (handle underside + blade tip), so the knife does not roll onto its edge.
    handle = [_octagon_loft(0.0, handle_len, hy, hz, hy, hz, hz, hz, chamfer=0.25)]
    blade_len, half_t = 0.175, 0.001
    outline = [(0.0, 0.011), (0.0, -0.029), (0.06, -0.028), (0.11, -0.023), (0.145, -0.014), (0.165, -0.004),
               (0.175, 0.006)]
    verts = []
    for x, y in outline:
        zc = hz - (hz - half_t) * x / blade_len  # blade mid-plane slopes from the handle centre to the tip
        verts += [(handle_len - 0.004 + x, y, zc - half_t), (handle_len - 0.004 + x, y, zc + half_t)]
    blade = [_mesh(verts)]
    return _recentred("kitchen_knife", [
        PartSpec("knife handle", tuple(handle), 0.09, FRICTION_PLASTIC, (0.12, 0.10, 0.10, 1.0)),
        PartSpec("knife blade", tuple(blade), 0.08, FRICTION_STEEL, (0.82, 0.84, 0.88, 1.0)),
    ], "chef's knife lying on its side, 17.5 cm blade, 11.5 cm handle")


def _screwdriver() -> ObjectSpec:
    # Lies on a flat of its hexagonal handle (no rolling); the shaft is held ~11 mm above the table.
    r_hex, length = 0.016, 0.100
    apothem = r_hex * np.cos(np.pi / 6)
    hexagon = [(r_hex * np.cos(a), r_hex * np.sin(a)) for a in np.arange(6) * np.pi / 3]
    handle = [_mesh([(x, y, apothem + z) for x in (0.0, length) for (y, z) in hexagon]),
              _segment((length - 0.002, 0, apothem), (length + 0.012, 0, apothem), 0.0075, "cylinder")]  # ferrule
    tip_x = length + 0.115
    shaft = [_segment((length + 0.008, 0, apothem), (tip_x, 0, apothem), 0.003, "cylinder"),
             _mesh([(tip_x - 0.001, y, apothem + z) for y in (-0.003, 0.003) for z in (-0.003, 0.003)]
                   + [(tip_x + 0.012, y, apothem + z) for y in (-0.003, 0.003) for z in (-0.0004, 0.0004)])]
    return _recentred("screwdriver", [
        PartSpec("screwdriver handle", tuple(handle), 0.07, FRICTION_RUBBER_GRIP, (0.95, 0.75, 0.10, 1.0)),
        PartSpec("screwdriver shaft", tuple(shaft), 0.025, FRICTION_STEEL, (0.70, 0.72, 0.75, 1.0)),
    ], "flat-blade screwdriver lying on its hexagonal handle, 23 cm long")


def _watering_can() -> ObjectSpec:
    r, h = 0.060, 0.150  # 1.5 l plastic can
    body = [_disc(r, 0.0, h), _disc(0.028, h - 0.002, h + 0.012, centre=(0.020, 0.0))]  # tank, filling collar
    handle = _tube_chain([(-0.030, 0, h - 0.010), (-0.035, 0, h + 0.040), (-0.075, 0, h + 0.040),
                          (-0.095, 0, h + 0.005), (-0.095, 0, 0.075), (-0.055, 0, 0.055)], radius=0.008)
    base, tip = np.array([0.045, 0.0, 0.030]), np.array([0.150, 0.0, 0.165])
    axis = (tip - base) / np.linalg.norm(tip - base)
    spout = [_frustum(base, tip, 0.012, 0.007), _segment(tip - 0.004 * axis, tip + 0.012 * axis, 0.017, "cylinder")]
    return _recentred("watering_can", [
        PartSpec("watering can body", tuple(body), 0.26, FRICTION_PLASTIC, (0.15, 0.60, 0.30, 1.0), graspable=False),
        PartSpec("watering can handle", tuple(handle), 0.05, FRICTION_PLASTIC, (0.95, 0.55, 0.10, 1.0)),
        PartSpec("watering can spout", tuple(spout), 0.04, FRICTION_PLASTIC, (0.20, 0.35, 0.75, 1.0)),
    ], "1.5 l plastic watering can, back loop handle, long spout with a rose")


def _kettle() -> ObjectSpec:
    r0, r1, h = 0.080, 0.056, 0.130  # stovetop kettle, ~1.7 l
    body = [_frustum((0, 0, 0.0), (0, 0, h), r0, r1, n=32), _disc(0.046, h - 0.002, h + 0.010),
            ConvexPiece("sphere", (0.012,), (0.0, 0.0, h + 0.018))]  # conical body, lid, lid knob
    # Arch handle from back to front over the lid, in the x-z plane.
    handle = _tube_chain([(-0.040, 0, h - 0.004), (-0.048, 0, h + 0.055), (-0.020, 0, h + 0.085),
                          (0.020, 0, h + 0.085), (0.048, 0, h + 0.055), (0.040, 0, h - 0.004)], radius=0.009)
    spout = [_frustum((0.055, 0, 0.035), (0.150, 0, 0.115), 0.016, 0.007)]
    return _recentred("kettle", [
        PartSpec("kettle body", tuple(body), 0.65, FRICTION_STEEL, (0.80, 0.80, 0.82, 1.0), graspable=False),
        PartSpec("kettle handle", tuple(handle), 0.08, FRICTION_PLASTIC, (0.10, 0.10, 0.12, 1.0)),
        PartSpec("kettle spout", tuple(spout), 0.05, FRICTION_STEEL, (0.55, 0.45, 0.30, 1.0)),
    ], "stovetop kettle, 16 cm base, arch handle over the lid, conical spout")


def _bottle() -> ObjectSpec:
    r, h_body = 0.033, 0.160  # 0.5 l water bottle, filled
    body = [_disc(r, 0.0, h_body), _frustum((0, 0, h_body - 0.001), (0, 0, 0.195), r, 0.0135, n=32),
            _disc(0.0125, 0.190, 0.212)]  # cylinder, shoulder, neck
    cap = [_disc(0.0150, 0.205, 0.225)]
    return _recentred("bottle", [
        PartSpec("bottle body", tuple(body), 0.50, FRICTION_PLASTIC, (0.55, 0.80, 0.95, 1.0)),
        PartSpec("bottle cap", tuple(cap), 0.003, FRICTION_PLASTIC, (0.10, 0.30, 0.85, 1.0)),
    ], "0.5 l plastic water bottle (filled), screw cap")


_BUILDERS: dict[str, Callable[[], ObjectSpec]] = {
    "mug": _mug,
    "big_pot": _big_pot,
    "double_handle_pot": _double_handle_pot,
    "hammer": _hammer,
    "kitchen_knife": _kitchen_knife,
    "watering_can": _watering_can,
    "screwdriver": _screwdriver,
    "kettle": _kettle,
    "bottle": _bottle,
}


def list_objects() -> list[str]:
    """Names of the library objects, in a stable order."""
    return list(_BUILDERS)


@functools.lru_cache(maxsize=None)
def get_object(name: str) -> ObjectSpec:
    """The library object called ``name`` (e.g. ``"mug"``); raises :class:`UnknownObjectError` listing valid names."""
    try:
        builder = _BUILDERS[name]
    except (KeyError, TypeError):
        raise UnknownObjectError(str(name), list(_BUILDERS)) from None
    spec = builder()
    log.debug("built library object %s: %d parts, %d pieces, %.3f kg", name, len(spec.parts),
              sum(len(p.pieces) for p in spec.parts), spec.mass_kg)
    return spec


__all__ = ["list_objects", "get_object"]
