"""Read RGB images from disk and encode them as data URLs for chat endpoints."""

from __future__ import annotations

import base64
from pathlib import Path

import cv2
import numpy as np

from roboseg.errors import ImageLoadError


def check_rgb(image_rgb: np.ndarray, what: str = "image") -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB array; raises ValueError naming the problem."""
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"{what} must be an (H, W, 3) RGB array, got shape {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"{what} must be uint8, got {img.dtype}")
    return img


def load_image_rgb(path: str | Path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 RGB; raises ImageLoadError for a missing or undecodable file."""
    p = Path(path)
    if not p.exists():
        raise ImageLoadError(str(p), "no such file")
    if not p.is_file():
        raise ImageLoadError(str(p), "not a regular file")
    data = np.fromfile(str(p), dtype=np.uint8)
    if data.size == 0:
        raise ImageLoadError(str(p), "file is empty")
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ImageLoadError(str(p), "not a decodable image (expected PNG, JPEG, ...)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def encode_data_url(image_rgb: np.ndarray, *, fmt: str = "png", jpeg_quality: int = 90,
                    max_side_px: int | None = None) -> str:
    """``data:image/png;base64,...`` (or jpeg) of an RGB image, downscaled so its longer side is <= max_side_px."""
    img = check_rgb(image_rgb)
    h, w = img.shape[:2]
    if max_side_px and max(h, w) > max_side_px:
        scale = max_side_px / max(h, w)
        img = cv2.resize(img, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if fmt == "png":
        ok, buf = cv2.imencode(".png", bgr)
        mime = "image/png"
    elif fmt in ("jpeg", "jpg"):
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        mime = "image/jpeg"
    else:
        raise ValueError(f"unknown image format {fmt!r}; valid: png, jpeg")
    if not ok:
        raise ValueError(f"could not encode the image as {fmt}")
    return f"data:{mime};base64,{base64.b64encode(buf.tobytes()).decode('ascii')}"
