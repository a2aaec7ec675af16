"""Headless picture of a cloud with grasp candidates drawn as gripper glyphs (matplotlib Agg, no display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roboseg.grasping.config import GripperGeometry
from roboseg.grasping.grasp import Grasp

# Most cloud points drawn (a random subset beyond that keeps the picture light).
MAX_DRAWN_POINTS = 6000
# Length of the glyph's stem behind the palm [m].
GLYPH_STEM_M = 0.04
SELECTED_COLOUR = "#e41a1c"
UNKNOWN_COLOUR = "#7f7f7f"
PART_COLOURS = ["#377eb8", "#4daf4a", "#984ea3", "#ff7f00", "#a65628", "#f781bf", "#17becf", "#bcbd22"]


def gripper_glyph(grasp: Grasp, finger_depth_m: float) -> np.ndarray:
    """Polyline (n, 3), base frame: left fingertip -> left finger base -> right finger base -> right fingertip, with
    NaN rows separating the stem behind the palm."""
    w = grasp.width_m / 2.0
    local = np.array([[0.0, w, 0.0], [-finger_depth_m, w, 0.0], [-finger_depth_m, -w, 0.0], [0.0, -w, 0.0],
                      [np.nan] * 3, [-finger_depth_m, 0.0, 0.0], [-finger_depth_m - GLYPH_STEM_M, 0.0, 0.0]])
    out = grasp.T_base_grasp.apply(np.nan_to_num(local))
    out[4] = np.nan
    return out


def draw_grasps(path: str | Path, points: np.ndarray, grasps: list[Grasp], *, part_of_point: np.ndarray | None = None,
                colours: np.ndarray | None = None, selected: int | None = None, top_k: int = 20,
                gripper: GripperGeometry | None = None, title: str = "", rng: np.random.Generator | None = None,
                dpi: int = 110) -> Path:
    """Write a PNG: the cloud (colours, else grey) and the ``top_k`` best grasps (colour = part, grey = unknown),
    the ``selected`` one (index into ``grasps``) thick and red."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    gripper = gripper or GripperGeometry()
    rng = rng or np.random.default_rng(0)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    keep = np.arange(len(pts))
    if len(pts) > MAX_DRAWN_POINTS:
        keep = np.sort(rng.choice(len(pts), MAX_DRAWN_POINTS, replace=False))
    fig = Figure(figsize=(7, 6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    if len(keep):
        c = (np.asarray(colours)[keep] / 255.0) if colours is not None else "#bbbbbb"
        ax.scatter(pts[keep, 0], pts[keep, 1], pts[keep, 2], s=1.0, c=c, depthshade=False, linewidths=0)
    parts = sorted({g.part for g in grasps if g.part is not None})
    colour_of = {p: PART_COLOURS[i % len(PART_COLOURS)] for i, p in enumerate(parts)}
    order = sorted(range(len(grasps)), key=lambda i: -grasps[i].score)[:top_k]
    if selected is not None and selected not in order:
        order.append(selected)
    for i in order:
        g = grasps[i]
        line = gripper_glyph(g, gripper.finger_depth_m)
        sel = i == selected
        ax.plot(line[:, 0], line[:, 1], line[:, 2], color=SELECTED_COLOUR if sel else colour_of.get(g.part,
                UNKNOWN_COLOUR), linewidth=3.0 if sel else 0.9, zorder=10 if sel else 5)
    handles = [ax.plot([], [], color=colour_of[p], label=p)[0] for p in parts]
    handles.append(ax.plot([], [], color=UNKNOWN_COLOUR, label="unknown part")[0])
    if selected is not None:
        handles.append(ax.plot([], [], color=SELECTED_COLOUR, linewidth=3, label="selected")[0])
    ax.legend(handles=handles, loc="upper left", fontsize=7)
    everything = [pts] + [gripper_glyph(grasps[i], gripper.finger_depth_m) for i in order]
    allp = np.concatenate(everything)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if len(allp):
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.02)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=35, azim=-60)
    if title:
        ax.set_title(title, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
