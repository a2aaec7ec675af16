"""All metrics of one part-labelled map against its ground truth (the ``metrics.json`` of ``roboseg map``)."""

from __future__ import annotations

import numpy as np

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.mapping.io import DEFAULT_TABLE_MARGIN_M, MapData
from roboseg.metrics.geometry import geometry_metrics
from roboseg.metrics.gt import DEFAULT_SUPPORT_EXCLUSION_M, GroundTruthSurface
from roboseg.metrics.parts import DEFAULT_MAX_DISTANCE_M, coverage_iou, part_iou


def evaluate_map(data: MapData, gt: GroundTruthSurface, *, max_distance_m: float = DEFAULT_MAX_DISTANCE_M,
                 support_exclusion_m: float | None = DEFAULT_SUPPORT_EXCLUSION_M,
                 table_top_z_m: float = TABLE_TOP_Z_M, table_margin_m: float = DEFAULT_TABLE_MARGIN_M) -> dict:
    """Part IoU (5 mm rule) and coverage IoU on the map's points above the table; geometry of the instance cloud.

    support_exclusion_m: GT points this close to the table top (the object's hidden footprint) are left out;
    None keeps them. Distances are reported in mm.
    """
    if support_exclusion_m is not None:
        gt = gt.without_support(support_exclusion_m, table_top_z_m)
    above = data.subset(data.points[:, 2] > table_top_z_m + table_margin_m)
    names = above.part_of()
    names = np.where(above.instance_ids < 0, "", names)
    piou = part_iou(above.points, names, gt, max_distance_m)
    ciou = coverage_iou(above.points, names, gt, max_distance_m)
    inst = data.instance_cloud(table_top_z_m, table_margin_m)
    geo = geometry_metrics(inst.points, gt)
    mm = 1e3
    return {
        "miou": piou.miou,
        "iou_per_part": piou.iou,
        "point_accuracy": piou.accuracy,
        "coverage_miou": ciou.miou,
        "coverage_iou_per_part": ciou.iou,
        "accuracy_mm": geo.accuracy_m * mm,
        "completeness_mm": geo.completeness_m * mm,
        "chamfer_mm": geo.chamfer_m * mm,
        "f1_5mm": geo.f1.get(5, 0.0),
        "f1_10mm": geo.f1.get(10, 0.0),
        "precision_5mm": geo.precision.get(5, 0.0),
        "recall_5mm": geo.recall.get(5, 0.0),
        "points_evaluated": piou.evaluated,
        "points_ignored_far": piou.ignored,
        "instance_cloud_points": len(inst),
        "gt_points": len(gt.points),
        "instances_per_part": {p: len(data.instances_of(p)) for p in gt.unique_part_names},
        "max_distance_mm": max_distance_m * mm,
        "support_exclusion_mm": None if support_exclusion_m is None else support_exclusion_m * mm,
    }
