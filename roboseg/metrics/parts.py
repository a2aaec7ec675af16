"""Point-level part IoU of a labelled cloud against ground-truth part labels.

Parts are compared by NAME: a predicted instance counts as its part name (through the instance table), and both
"pot handle" instances of the double-handle pot are one class, as are its two ground-truth handles.

- :func:`part_iou` (the SPEC's "Part IoU"): over the *predicted* points within ``max_distance_m`` (5 mm) of the
  ground-truth surface (farther points are ignored); each takes the label of its nearest GT point. For part p:
  IoU = TP / (TP + FP + FN) with TP = predicted p and GT p, FP = predicted p and GT not p, FN = GT p but predicted
  something else or unlabelled. Unlabelled predicted points near the surface are therefore misses.
- :func:`coverage_iou`: over the *GT* sample; each GT point takes the label of the nearest predicted point if one
  lies within ``max_distance_m``, else it is unreconstructed (a miss for its part). A part never reconstructed
  scores 0 instead of vanishing from the mean.

mIoU is the mean over the part names present in the ground truth.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from roboseg.metrics.gt import GroundTruthSurface

DEFAULT_MAX_DISTANCE_M = 0.005
_NONE = ""


@dataclass
class PartIoU:
    """iou per part name, their mean, and the counts behind them (points evaluated, ignored as too far)."""

    iou: dict[str, float]
    miou: float
    accuracy: float
    tp: dict[str, int]
    fp: dict[str, int]
    fn: dict[str, int]
    evaluated: int
    ignored: int

    def to_dict(self) -> dict:
        return asdict(self)


def _score(pred: np.ndarray, truth: np.ndarray, parts: list[str], evaluated: int, ignored: int) -> PartIoU:
    iou, tp, fp, fn = {}, {}, {}, {}
    for p in parts:
        t = int(np.count_nonzero((pred == p) & (truth == p)))
        f_p = int(np.count_nonzero((pred == p) & (truth != p)))
        f_n = int(np.count_nonzero((pred != p) & (truth == p)))
        tp[p], fp[p], fn[p] = t, f_p, f_n
        denom = t + f_p + f_n
        iou[p] = t / denom if denom else 0.0
    miou = float(np.mean([iou[p] for p in parts])) if parts else 0.0
    acc = float(np.mean(pred == truth)) if len(pred) else 0.0
    return PartIoU(iou, miou, acc, tp, fp, fn, evaluated, ignored)


def part_iou(points: np.ndarray, part_names: np.ndarray, gt: GroundTruthSurface,
             max_distance_m: float = DEFAULT_MAX_DISTANCE_M) -> PartIoU:
    """Part IoU of predicted ``points`` (N, 3) m labelled with ``part_names`` (N,) ('' = unlabelled)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pred = np.asarray(part_names, dtype=object).reshape(-1)
    if len(pred) != len(pts):
        raise ValueError(f"{len(pts)} points but {len(pred)} labels")
    parts = gt.unique_part_names
    if len(pts) == 0:
        return _score(np.zeros(0, object), np.zeros(0, object), parts, 0, 0)
    d, i = gt.tree().query(pts)
    near = d <= max_distance_m
    truth = gt.part_of_point[i[near]]
    return _score(pred[near], truth, parts, int(near.sum()), int((~near).sum()))


def coverage_iou(points: np.ndarray, part_names: np.ndarray, gt: GroundTruthSurface,
                 max_distance_m: float = DEFAULT_MAX_DISTANCE_M) -> PartIoU:
    """Coverage-aware part IoU: evaluated on the GT sample, unreconstructed GT points count as misses."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pred_names = np.asarray(part_names, dtype=object).reshape(-1)
    parts = gt.unique_part_names
    truth = gt.part_of_point
    if len(pts) == 0:
        return _score(np.full(len(truth), _NONE, object), truth, parts, len(truth), 0)
    d, i = cKDTree(pts).query(gt.points)
    pred = np.where(d <= max_distance_m, pred_names[i], _NONE)
    return _score(pred, truth, parts, len(truth), int(np.count_nonzero(d > max_distance_m)))
