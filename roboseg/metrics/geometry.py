"""Geometric quality of a reconstructed cloud against a ground-truth surface sample (distances in metres)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from roboseg.metrics.gt import GroundTruthSurface

DEFAULT_F1_THRESHOLDS_M = (0.005, 0.010)


@dataclass
class GeometryMetrics:
    """accuracy: mean recon -> GT distance; completeness: mean GT -> recon distance; chamfer = their sum (m).
    precision / recall / f1 per threshold (key: threshold in mm)."""

    accuracy_m: float
    completeness_m: float
    chamfer_m: float
    precision: dict[int, float]
    recall: dict[int, float]
    f1: dict[int, float]
    num_points: int
    num_gt_points: int

    def to_dict(self) -> dict:
        return asdict(self)


def _f1(p: float, r: float) -> float:
    return 0.0 if p + r <= 0 else 2 * p * r / (p + r)


def geometry_metrics(points: np.ndarray, gt: GroundTruthSurface,
                     thresholds_m=DEFAULT_F1_THRESHOLDS_M) -> GeometryMetrics:
    """Accuracy, completeness, Chamfer and F1@thresholds of ``points`` (N, 3) m against ``gt``.

    An empty cloud has infinite accuracy/completeness and F1 0.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    keys = [int(round(t * 1e3)) for t in thresholds_m]
    if len(pts) == 0:
        zero = {k: 0.0 for k in keys}
        return GeometryMetrics(float("inf"), float("inf"), float("inf"), zero, dict(zero), dict(zero), 0,
                               len(gt.points))
    d_acc = gt.tree().query(pts)[0]
    d_comp = cKDTree(pts).query(gt.points)[0]
    prec = {k: float(np.mean(d_acc < t)) for k, t in zip(keys, thresholds_m)}
    rec = {k: float(np.mean(d_comp < t)) for k, t in zip(keys, thresholds_m)}
    acc, comp = float(d_acc.mean()), float(d_comp.mean())
    return GeometryMetrics(acc, comp, acc + comp, prec, rec, {k: _f1(prec[k], rec[k]) for k in keys}, len(pts),
                           len(gt.points))
