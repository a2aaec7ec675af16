"""Evaluation of part-labelled maps against ground truth (SPEC "Evaluation"), usable on any cloud + ground truth.

- :mod:`roboseg.metrics.gt`: the ground-truth surface (points with part names), ``load_gt_surface(path)``.
- :mod:`roboseg.metrics.parts`: point-level part IoU with the 5 mm rule, mIoU, coverage-aware IoU.
- :mod:`roboseg.metrics.geometry`: accuracy, completeness, Chamfer, F1 at distance thresholds.
- :mod:`roboseg.metrics.evaluate`: everything for one map (the ``metrics.json`` of ``roboseg map``).
"""

from roboseg.metrics.evaluate import evaluate_map
from roboseg.metrics.geometry import GeometryMetrics, geometry_metrics
from roboseg.metrics.gt import GroundTruthSurface, load_gt_surface
from roboseg.metrics.parts import PartIoU, coverage_iou, part_iou

__all__ = ["evaluate_map", "GeometryMetrics", "geometry_metrics", "GroundTruthSurface", "load_gt_surface",
           "PartIoU", "coverage_iou", "part_iou"]
