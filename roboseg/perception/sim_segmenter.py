"""Simulated segmenter: the twin's ground-truth part labels passed through a noise model of a real segmenter.

A SIMULATED STAND-IN for SAM3 (it says so in the log and through ``simulated = True``). It needs the keyframe's
ground-truth label image (``RGBDFrame.labels``: part index per pixel, -1 background) and the object's part names
(index order of :class:`roboseg.objects.spec.ObjectSpec`). The label image reaches it either through
:meth:`SimSegmenter.segment_frame` or, when it sits behind a wrapper that only forwards ``segment(image,
prompts)``, through the :func:`ground_truth` context set by the caller (the mapper does this for every keyframe).

Noise, per image, from a seeded generator (all rates configurable, defaults those of a good but imperfect model):

- a small image shift of all masks (colour/label misregistration), up to ``shift_px``;
- per mask: boundary jitter (erode or dilate by up to ``boundary_jitter_px``), a miss (``miss_rate``), a split
  into two masks along a random line through its centre (``split_rate``), a confusion with a neighbouring part
  (``confusion_rate``: the mask keeps its pixels but takes the label of the part it touches most);
- spurious blobs: a Poisson number (mean ``spurious_rate``) of elliptic blobs near the object with a random
  prompt as label;
- masks below ``min_area_px`` are dropped (as SAM3 post-processing does); scores are drawn in ``score_range``.
"""

from __future__ import annotations

import contextlib
import logging
import threading

import numpy as np
from pydantic import Field

from roboseg.config_base import Section
from roboseg.perception.segmenter import PartMask, Segmenter, check_segment_inputs

log = logging.getLogger(__name__)

_local = threading.local()


@contextlib.contextmanager
def ground_truth(labels: np.ndarray | None):
    """Make ``labels`` (H, W) int the ground truth of the next ``segment`` calls on this thread."""
    prev = getattr(_local, "labels", None)
    _local.labels = labels
    try:
        yield
    finally:
        _local.labels = prev


class SimSegmenterConfig(Section):
    """Noise model of the simulated segmenter (rates per mask unless stated)."""

    boundary_jitter_px: int = Field(2, ge=0, le=20, description="max erosion/dilation of a mask boundary [px]")
    miss_rate: float = Field(0.05, ge=0, le=1, description="probability a visible part gets no mask [-]")
    split_rate: float = Field(0.05, ge=0, le=1, description="probability a mask is split in two [-]")
    confusion_rate: float = Field(0.03, ge=0, le=1, description="probability a mask takes a neighbouring "
                                                               "part's label [-]")
    spurious_rate: float = Field(0.10, ge=0, le=10, description="mean number of spurious blobs per image [-]")
    spurious_radius_px: tuple[int, int] = Field((6, 20), description="radius range of a spurious blob [px]")
    shift_px: float = Field(1.0, ge=0, le=20, description="max whole-image mask shift per image [px]")
    min_area_px: int = Field(30, ge=0, description="masks smaller than this are dropped [px]")
    score_range: tuple[float, float] = Field((0.6, 0.98), description="range of the reported scores [-]")
    neighbour_distance_px: int = Field(4, ge=1, description="parts closer than this in the image are "
                                                            "neighbours (for confusions) [px]")


# Second word of the generator seed, so the segmenter's stream differs from other generators seeded with `seed`.
_RNG_TAG = 0x5E6


class SimSegmenter(Segmenter):
    """Ground truth + noise. ``part_names``: index order of the label image; ``seed``: the noise generator."""

    name = "sim"
    simulated = True

    def __init__(self, config: SimSegmenterConfig | None = None, *, part_names: list[str], seed: int = 0,
                 rng: np.random.Generator | None = None):
        if not part_names:
            raise ValueError("the simulated segmenter needs the object's part names (index order of the labels)")
        self.cfg = config or SimSegmenterConfig()
        self.part_names = list(part_names)
        self.rng = rng if rng is not None else np.random.default_rng([int(seed), _RNG_TAG])
        # Seeded (no generator passed): the noise of a frame from segment_frame() depends only on (seed, frame
        # index), so the same frame gets the same masks whichever frames were segmented before it (keyframe
        # choices of different pose sources, dropped keyframes) and runs stay comparable.
        self._frame_seed = None if rng is not None else int(seed)
        self._lock = threading.Lock()
        self.calls = 0
        log.info("segmenter: SIMULATED stand-in (ground-truth part labels of %d parts through a noise model: "
                 "jitter %d px, miss %.2f, split %.2f, confusion %.2f, spurious %.2f/image, shift %.1f px)",
                 len(self.part_names), self.cfg.boundary_jitter_px, self.cfg.miss_rate, self.cfg.split_rate,
                 self.cfg.confusion_rate, self.cfg.spurious_rate, self.cfg.shift_px)

    # --- interface --------------------------------------------------------------------------------------------
    def segment(self, image_rgb: np.ndarray, prompts: list[str]) -> list[PartMask]:
        img = check_segment_inputs(image_rgb, prompts)
        labels = getattr(_local, "labels", None)
        if labels is None:
            raise ValueError("the simulated segmenter needs the frame's ground-truth labels: call "
                             "segment_frame(frame, prompts) or wrap segment() in sim_segmenter.ground_truth(labels); "
                             "it cannot segment real images (use perception.segmenter.backend=sam3)")
        return self.segment_labels(np.asarray(labels), prompts, img.shape[:2])

    def segment_frame(self, frame, prompts: list[str]) -> list[PartMask]:
        """Segment an :class:`RGBDFrame` from the simulator (uses its ``labels``)."""
        check_segment_inputs(frame.colour, prompts)
        if frame.labels is None:
            raise ValueError(f"frame {frame.index} has no ground-truth labels (not from the simulator?)")
        rng = None
        if self._frame_seed is not None and isinstance(getattr(frame, "index", None), (int, np.integer)):
            rng = np.random.default_rng([self._frame_seed, _RNG_TAG, int(frame.index)])
        return self.segment_labels(frame.labels, prompts, frame.colour.shape[:2], rng=rng)

    # --- the noise model --------------------------------------------------------------------------------------
    def segment_labels(self, labels: np.ndarray, prompts: list[str], shape: tuple[int, int],
                       rng: np.random.Generator | None = None) -> list[PartMask]:
        """Noisy masks from a label image; ``rng``: this call's generator (default: the segmenter's own)."""
        import cv2

        labels = np.asarray(labels)
        if labels.shape != tuple(shape):
            raise ValueError(f"ground-truth labels are {labels.shape}, the image is {tuple(shape)}")
        with self._lock:  # one generator, deterministic call order
            rng = self.rng if rng is None else rng
            self.calls += 1
            c = self.cfg
            h, w = labels.shape
            lab = labels.astype(np.int32)
            if c.shift_px > 0:
                dx, dy = rng.uniform(-c.shift_px, c.shift_px, 2)
                m = np.float32([[1, 0, dx], [0, 1, dy]])
                lab = cv2.warpAffine(lab.astype(np.float32), m, (w, h), flags=cv2.INTER_NEAREST,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=-1).astype(np.int32)
            wanted = set(prompts)
            present = [i for i in np.unique(lab) if 0 <= i < len(self.part_names)]
            part_masks = {int(i): lab == i for i in present}
            out: list[tuple[np.ndarray, str]] = []
            for i, mask in part_masks.items():
                name = self.part_names[i]
                if name not in wanted or rng.random() < c.miss_rate:
                    continue
                if rng.random() < c.confusion_rate:
                    other = self._neighbour(i, mask, part_masks, wanted)
                    if other is not None:
                        name = other
                mask = self._jitter(mask, rng)
                if rng.random() < c.split_rate:
                    out.extend((piece, name) for piece in self._split(mask, rng))
                else:
                    out.append((mask, name))
            n_spurious = rng.poisson(c.spurious_rate) if c.spurious_rate > 0 else 0
            for _ in range(n_spurious):
                blob = self._blob(lab, rng)
                if blob is not None:
                    out.append((blob, prompts[int(rng.integers(len(prompts)))]))
            lo, hi = c.score_range
            masks, per_label = [], {}
            for mask, name in out:
                if np.count_nonzero(mask) < max(c.min_area_px, 1):
                    continue
                k = per_label.get(name, 0)
                per_label[name] = k + 1
                masks.append(PartMask(mask, name, float(rng.uniform(lo, hi)), k))
            return masks

    def _neighbour(self, i: int, mask: np.ndarray, part_masks: dict, wanted: set) -> str | None:
        import cv2

        r = self.cfg.neighbour_distance_px
        grown = cv2.dilate(mask.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)).astype(bool)
        best, best_n = None, 0
        for j, other in part_masks.items():
            name = self.part_names[j]
            if j == i or name == self.part_names[i] or name not in wanted:
                continue
            n = int(np.count_nonzero(grown & other))
            if n > best_n:
                best, best_n = name, n
        return best

    def _jitter(self, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        import cv2

        j = self.cfg.boundary_jitter_px
        if j <= 0:
            return mask
        r = int(rng.integers(-j, j + 1))
        if r == 0:
            return mask
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * abs(r) + 1, 2 * abs(r) + 1))
        m = mask.astype(np.uint8)
        m = cv2.dilate(m, k) if r > 0 else cv2.erode(m, k)
        return m.astype(bool)

    @staticmethod
    def _split(mask: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
        rows, cols = np.nonzero(mask)
        if len(rows) < 2:
            return [mask]
        cy, cx = rows.mean(), cols.mean()
        a = rng.uniform(0, np.pi)
        side = (cols - cx) * np.cos(a) + (rows - cy) * np.sin(a) > 0
        out = []
        for s in (side, ~side):
            m = np.zeros_like(mask)
            m[rows[s], cols[s]] = True
            out.append(m)
        return out

    def _blob(self, lab: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        import cv2

        obj = np.nonzero(lab >= 0)
        h, w = lab.shape
        if len(obj[0]) == 0:
            cy, cx = h / 2, w / 2
            spread_y, spread_x = h / 4, w / 4
        else:  # near the object: inside its bounding box grown by half its size
            y0, y1, x0, x1 = obj[0].min(), obj[0].max(), obj[1].min(), obj[1].max()
            cy, cx = (y0 + y1) / 2, (x0 + x1) / 2
            spread_y, spread_x = (y1 - y0) * 0.75 + 1, (x1 - x0) * 0.75 + 1
        y = int(np.clip(cy + rng.uniform(-spread_y, spread_y), 0, h - 1))
        x = int(np.clip(cx + rng.uniform(-spread_x, spread_x), 0, w - 1))
        r0, r1 = self.cfg.spurious_radius_px
        ax = (int(rng.integers(r0, r1 + 1)), int(rng.integers(r0, r1 + 1)))
        m = np.zeros((h, w), np.uint8)
        cv2.ellipse(m, (x, y), ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        return m.astype(bool)
