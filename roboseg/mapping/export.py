"""Export of a finished map: the map folder files (``roboseg.mapping.io``) and a two-view picture with a legend."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.mapping.io import DEFAULT_TABLE_MARGIN_M, UNLABELLED, MapData, write_map

log = logging.getLogger(__name__)

PICTURE_FILE = "map.png"
# Most points drawn per view (matplotlib scatter stays fast and the picture legible).
MAX_PICTURE_POINTS = 40000
UNLABELLED_RGB = (0.78, 0.78, 0.78)
_VIEWS = ((30.0, -60.0, "oblique view"), (88.0, -90.0, "top view"))


def instance_colours(ids) -> dict[int, tuple[float, float, float]]:
    """A distinct colour per instance id (tab10 / tab20 cycle), stable across runs."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if len(ids) <= 10 else "tab20"]
    return {int(i): tuple(cmap(k % cmap.N)[:3]) for k, i in enumerate(sorted(ids))}


def render_map_picture(data: MapData, path: str | Path, *, title: str = "", rng_seed: int = 0,
                       table_top_z_m: float = TABLE_TOP_Z_M, table_margin_m: float = DEFAULT_TABLE_MARGIN_M) -> Path:
    """The labelled cloud (table top dropped) from two viewpoints, unlabelled points grey, a legend of instances."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    path = Path(path)
    keep = data.points[:, 2] > table_top_z_m + table_margin_m
    pts, ids = data.points[keep], data.instance_ids[keep]
    if len(pts) > MAX_PICTURE_POINTS:
        sel = np.random.default_rng(rng_seed).choice(len(pts), MAX_PICTURE_POINTS, replace=False)
        pts, ids = pts[sel], ids[sel]
    colours = instance_colours(data.instances)
    n_unl = int(np.count_nonzero(ids == UNLABELLED))
    lim = None
    if len(pts):
        # Frame the labelled object (stray unlabelled geometry, e.g. a robot link, would shrink it).
        frame_pts = pts[ids != UNLABELLED] if np.count_nonzero(ids != UNLABELLED) >= 10 else pts
        lo, hi = np.percentile(frame_pts, 0.5, axis=0), np.percentile(frame_pts, 99.5, axis=0)
        c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2 * 1.1, 1e-3)
        lim = (c - r, c + r)
        inside = np.all((pts >= lim[0]) & (pts <= lim[1]), axis=1)  # 3D axes do not clip scatter points
        pts, ids = pts[inside], ids[inside]
    rgb = np.array([colours.get(int(i), UNLABELLED_RGB) for i in ids]) if len(ids) else np.zeros((0, 3))
    fig = plt.figure(figsize=(11, 5.2), dpi=110)
    for k, (elev, azim, name) in enumerate(_VIEWS):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=rgb, s=0.6, depthshade=False, linewidths=0)
        if lim is not None:
            ax.set_xlim(lim[0][0], lim[1][0])
            ax.set_ylim(lim[0][1], lim[1][1])
            ax.set_zlim(lim[0][2], lim[1][2])
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(name, fontsize=9)
    handles = [plt.Line2D([], [], marker="o", ls="", color=colours[i],
                          label=f"{i}: {data.instances[i].part} ({data.instances[i].voxels} voxels)")
               for i in sorted(data.instances)]
    handles.append(plt.Line2D([], [], marker="o", ls="", color=UNLABELLED_RGB, label=f"unlabelled ({n_unl} pts)"))
    fig.legend(handles=handles, loc="lower center", ncol=min(4, len(handles)), fontsize=8, frameon=False)
    fig.suptitle(title or f"part-labelled map: {len(data)} points, {len(data.instances)} instances", fontsize=10)
    fig.subplots_adjust(bottom=0.16, top=0.9, left=0.02, right=0.98, wspace=0.05)
    fig.savefig(path)
    plt.close(fig)
    return path


def export_map(data: MapData, out_dir: str | Path, *, picture: bool = True, title: str = "",
               table_top_z_m: float = TABLE_TOP_Z_M, table_margin_m: float = DEFAULT_TABLE_MARGIN_M) -> dict[str, Path]:
    """Write ``cloud.ply``, ``instance_cloud.ply``, ``instances.json`` and (``picture``) ``map.png``."""
    paths = write_map(out_dir, data, table_top_z_m=table_top_z_m, table_margin_m=table_margin_m)
    if picture:
        paths["picture"] = render_map_picture(data, Path(out_dir) / PICTURE_FILE, title=title,
                                              table_top_z_m=table_top_z_m, table_margin_m=table_margin_m)
    return paths
