"""Headless matplotlib figures of the report (PNG files next to ``report.html``), drawn from the summaries."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

DPI = 100
COLOURS = {"K=1": "#e15759", "K=3": "#4e79a7", "mask": "#76b7b2", "kinematic": "#4e79a7", "odometry": "#f28e2b",
           "fused": "#59a14f"}
FALLBACK = ["#9c755f", "#b07aa1", "#edc948", "#bab0ac"]


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path.name


def _ms(stat: dict | None, key: str = "median_ms") -> float:
    return float(stat[key]) if stat and stat.get("n") else float("nan")


def segmentation_sweep(summ: dict, ks: list[int], path: Path) -> str:
    levels = sorted(float(x) for x in summ["by_level"])
    by = {float(k): v for k, v in summ["by_level"].items()}
    fig = _figure(10, 3.8)
    for j, (prefix, title) in enumerate((("miou", "map mIoU (5 mm rule)"), ("coverage_miou", "coverage mIoU"))):
        ax = fig.add_subplot(1, 2, j + 1)
        series = [(f"K={k}", f"{prefix}_k{k}") for k in ks] + [("mask", "mask_miou")]
        for name, key in series:
            m = np.array([by[lv][key]["mean"] for lv in levels])
            s = np.array([by[lv][key]["std"] for lv in levels])
            label = "single-view masks" if name == "mask" else f"fused map, {name}"
            c = COLOURS.get(name, FALLBACK[0])
            ax.plot(levels, m, marker="o", color=c, ls="--" if name == "mask" else "-", label=label)
            ax.fill_between(levels, m - s, m + s, color=c, alpha=0.15, linewidth=0)
        ax.set_xlabel("segmenter noise level [x default]")
        ax.set_ylabel("IoU [-]")
        ax.set_ylim(0, 1.02)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    return _save(fig, path)


def segmentation_objects(rows: list[dict], ks: list[int], level: float, path: Path) -> str:
    at = [r for r in rows if r["noise_level"] == level]
    objects = list(dict.fromkeys(r["object"] for r in at))
    series = [("mask", "single-view masks")] + [(f"K={k}", f"fused map, K={k}") for k in ks]
    fig = _figure(max(6.0, 1.1 * len(objects) + 2), 3.6)
    ax = fig.add_subplot(1, 1, 1)
    w = 0.8 / len(series)
    for j, (name, label) in enumerate(series):
        vals = []
        for o in objects:
            ro = [r for r in at if r["object"] == o]
            if name == "mask":
                v = [r["mask_miou"] for r in ro if r["top_k"] == ks[0]]
            else:
                v = [r["miou"] for r in ro if r["top_k"] == int(name[2:])]
            vals.append(np.nanmean(v) if v else np.nan)
        ax.bar(np.arange(len(objects)) + (j - (len(series) - 1) / 2) * w, vals, w, label=label,
               color=COLOURS.get(name, FALLBACK[j % len(FALLBACK)]))
    ax.set_xticks(range(len(objects)))
    ax.set_xticklabels([o.replace("_", " ") for o in objects], rotation=20, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("mIoU [-]")
    ax.set_title(f"mIoU per object at the default segmenter noise (x{level:g})", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncol=len(series), loc="lower right")
    return _save(fig, path)


def geometry(summ: dict, path: Path) -> str:
    keys = list(summ)
    levels = list(dict.fromkeys(k.rsplit("/", 1)[0] for k in keys))
    srcs = list(dict.fromkeys(k.rsplit("/", 1)[1] for k in keys))
    metrics = (("chamfer_mm", "Chamfer [mm]"), ("f1_5mm", "F1@5mm [-]"), ("pose_error_mm", "camera pose error [mm]"))
    fig = _figure(12, 3.6)
    w = 0.8 / max(len(srcs), 1)
    for i, (m, label) in enumerate(metrics):
        ax = fig.add_subplot(1, len(metrics), i + 1)
        for j, s in enumerate(srcs):
            vals = [summ.get(f"{lv}/{s}", {}).get(m, {}) for lv in levels]
            mean = [v.get("mean", np.nan) for v in vals]
            std = [v.get("std", 0.0) if v.get("n", 0) > 1 else 0.0 for v in vals]
            ax.bar(np.arange(len(levels)) + (j - (len(srcs) - 1) / 2) * w, mean, w, yerr=std, capsize=3, label=s,
                   color=COLOURS.get(s, FALLBACK[j % len(FALLBACK)]))
        ax.set_xticks(range(len(levels)))
        ax.set_xticklabels([f"hand-eye {lv.replace('/', ' / ')}" for lv in levels], fontsize=8)
        ax.set_ylabel(label)
        if m == "pose_error_mm":
            from matplotlib.ticker import ScalarFormatter

            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(ScalarFormatter())
            ax.yaxis.set_minor_formatter(ScalarFormatter())
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Instance-cloud geometry by pose source (mean ± std over objects)", fontsize=10)
    return _save(fig, path)


def profile_components(table_rows: list[tuple[str, dict | None]], path: Path) -> str:
    rows = [(n, s) for n, s in table_rows if s and s.get("n")]
    fig = _figure(9, 0.42 * len(rows) + 1.2)
    ax = fig.add_subplot(1, 1, 1)
    y = np.arange(len(rows))
    med = [s["median_ms"] for _, s in rows]
    p95 = [s["p95_ms"] for _, s in rows]
    ax.barh(y, med, color="#4e79a7", label="median")
    ax.scatter(p95, y, color="#e15759", marker="|", s=200, label="p95", zorder=3)
    ax.set_yticks(y)
    ax.set_yticklabels([n for n, _ in rows], fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("time per call [ms] (log scale)")
    ax.grid(axis="x", alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("Runtime per component and call", fontsize=10)
    return _save(fig, path)


def profile_growth(p: dict, path: Path) -> str:
    fig = _figure(12, 3.8)
    vg = p["voxel_growth"]
    ax = fig.add_subplot(1, 3, 1)
    v = [r["voxel_size_m"] * 1e3 for r in vg]
    for name, get, c in (("integration", lambda r: _ms(r["integration"]), "#4e79a7"),
                         ("voting", lambda r: _ms(r["voting"]), "#f28e2b"),
                         ("snapshot", lambda r: r["snapshot_s"] * 1e3, "#59a14f"),
                         ("proposal", lambda r: r["proposal_s"] * 1e3, "#b07aa1"),
                         ("assignment", lambda r: r["assignment_s"] * 1e3, "#9c755f")):
        ax.plot(v, [get(r) for r in vg], marker="o", color=c, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("TSDF voxel size [mm]")
    ax.set_ylabel("median time per call [ms]")
    ax.set_title("cost vs voxel size", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best", framealpha=0.6)
    ax = fig.add_subplot(1, 3, 2)
    ax.plot(v, [r["memory"]["peak_mib"] for r in vg], marker="o", color="#e15759", label="peak RSS")
    ax.plot(v, [r["memory"]["growth_mib"] for r in vg], marker="v", color="#f28e2b", label="RSS growth")
    ax.plot(v, [r["tsdf_used_mib"] for r in vg], marker="s", color="#4e79a7", label="TSDF blocks")
    ax.set_xlabel("TSDF voxel size [mm]")
    ax.set_ylabel("memory [MiB]")
    ax2 = ax.twinx()
    ax2.plot(v, [r["map_points"] for r in vg], marker="^", color="#59a14f", ls="--", label="map points")
    ax2.set_ylabel("map points [-]")
    ax.set_title("memory and map size vs voxel size", fontsize=10)
    ax.grid(alpha=0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7)
    ax = fig.add_subplot(1, 3, 3)
    rg = p["resolution_growth"]
    px = [r["resolution"][0] * r["resolution"][1] / 1e3 for r in rg]
    for name, key, c in (("render", "render", "#bab0ac"), ("camera read", "camera_read", "#9c755f"),
                         ("odometry", "odometry", "#f28e2b"), ("integration", "integration", "#4e79a7"),
                         ("segmentation", "segmentation", "#76b7b2"), ("voting", "voting", "#59a14f")):
        ax.plot(px, [_ms(r[key]) for r in rg], marker="o", color=c, label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.minorticks_off()
    ax.set_xticks(px)
    ax.set_xticklabels([f"{r['resolution'][0]}x{r['resolution'][1]}" for r in rg], fontsize=8)
    ax.set_xlabel("image resolution")
    ax.set_ylabel("median time per call [ms]")
    ax.set_title("cost vs image resolution", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return _save(fig, path)
