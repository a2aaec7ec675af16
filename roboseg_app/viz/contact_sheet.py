"""Contact sheet of a scan: a grid of frames with their part-label overlays and captions."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from roboseg.camera.frame import RGBDFrame

SHEET_COLUMNS = 4
THUMB_WIDTH_PX = 320
CAPTION_PX = 22
CAPTION_FONT_SCALE = 0.45


def pick_evenly(n_total: int, n_pick: int) -> list[int]:
    """``n_pick`` indices spread evenly over ``range(n_total)`` (first and last included)."""
    if n_total <= 0:
        return []
    n_pick = min(n_pick, n_total)
    return sorted(set(np.linspace(0, n_total - 1, n_pick).round().astype(int).tolist()))


def _thumb(frame: RGBDFrame, part_names: Sequence[str], width: int) -> np.ndarray:
    import cv2

    from roboseg.sim.snapshot import label_overlay

    if frame.labels is not None:
        img = label_overlay(frame.colour, frame.labels, list(part_names))[: frame.colour.shape[0]]
    else:
        img = frame.colour
    depth_vis = frame.depth.copy()
    valid = depth_vis > 0
    if valid.any():
        lo, hi = np.percentile(depth_vis[valid], [2, 98])
        depth_vis = np.clip((depth_vis - lo) / max(hi - lo, 1e-6), 0, 1)
    depth_rgb = cv2.applyColorMap((255 * (1 - depth_vis)).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[:, :, ::-1].copy()
    depth_rgb[~valid] = 0
    pair = np.hstack([img, depth_rgb])
    h = int(round(pair.shape[0] * (2 * width) / pair.shape[1]))
    pair = cv2.resize(pair, (2 * width, h), interpolation=cv2.INTER_AREA)
    cap = np.full((CAPTION_PX, pair.shape[1], 3), 255, np.uint8)
    n_valid = f"{frame.valid_depth_fraction:.0%} valid depth"
    cv2.putText(cap, f"frame {frame.index}  t={frame.timestamp:.2f} s  {n_valid}", (4, CAPTION_PX - 7),
                cv2.FONT_HERSHEY_SIMPLEX, CAPTION_FONT_SCALE, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([cap, pair])


def _legend(part_names: Sequence[str], width: int) -> np.ndarray:
    import cv2

    from roboseg.sim.snapshot import part_colour

    text = "left: ground-truth part labels over colour; right: depth (near = bright, black = invalid)"
    rows = [text] + [f"{i}: {n}" for i, n in enumerate(part_names)]
    panel = np.full((CAPTION_PX * len(rows) + 4, width, 3), 255, np.uint8)
    for k, row in enumerate(rows):
        y = CAPTION_PX * (k + 1) - 6
        x = 6
        if k > 0:
            cv2.rectangle(panel, (6, y - 12), (20, y + 2), part_colour(k - 1), -1)
            x = 26
        cv2.putText(panel, row, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return panel


def contact_sheet(frames: Sequence[RGBDFrame], part_names: Sequence[str], title: str = "",
                  columns: int = SHEET_COLUMNS // 2, width: int = THUMB_WIDTH_PX) -> np.ndarray:
    """RGB image: per frame the label overlay and the depth (colour-mapped, black = invalid), in a grid."""
    import cv2

    thumbs = [_thumb(f, part_names, width) for f in frames]
    if not thumbs:
        raise ValueError("a contact sheet needs at least one frame")
    th, tw = thumbs[0].shape[:2]
    rows = (len(thumbs) + columns - 1) // columns
    sheet = np.full((rows * th, columns * tw, 3), 255, np.uint8)
    for k, t in enumerate(thumbs):
        r, c = divmod(k, columns)
        sheet[r * th:r * th + t.shape[0], c * tw:c * tw + t.shape[1]] = t
    legend = _legend(part_names, sheet.shape[1])
    head = np.full((CAPTION_PX + 8, sheet.shape[1], 3), 255, np.uint8)
    cv2.putText(head, title, (6, CAPTION_PX), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([head, sheet, legend])


def write_contact_sheet(path: str | Path, frames: Sequence[RGBDFrame], part_names: Sequence[str],
                        title: str = "") -> Path:
    import cv2

    img = contact_sheet(frames, part_names, title)
    cv2.imwrite(str(path), img[:, :, ::-1])
    return Path(path)
