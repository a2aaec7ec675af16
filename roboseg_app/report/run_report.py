"""The run report: one HTML page a person can read, with its pictures as files next to it.

``write_run_artefacts`` writes, into the run folder: ``grasps.json`` / ``grasp_stats.json`` / ``grasps.png``
(candidates, the chosen one red), ``keyframes/kf_NN.png`` (segmenter masks the mapper voted with, over the
keyframe), ``map/labelled_cloud.png`` (the part-labelled cloud from two viewpoints) and ``report.html``.
"""

from __future__ import annotations

import html
import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

REPORT_FILE = "report.html"
KEYFRAME_DIR = "keyframes"
CLOUD_PICTURE = "map/labelled_cloud.png"
# Mask tint strength in keyframe overlays [-].
OVERLAY_ALPHA = 0.45
# Points drawn in the labelled-cloud picture (a random subset above that).
CLOUD_PICTURE_POINTS = 12000
PALETTE = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240),
           (240, 50, 230), (210, 245, 60), (0, 128, 128), (170, 110, 40)]
UNLABELLED_RGB = (170, 170, 170)
# Pictures show the map around the labelled points, grown by this much [m].
PICTURE_MARGIN_M = 0.06


def part_colours(names: list[str]) -> dict[str, tuple[int, int, int]]:
    return {n: PALETTE[i % len(PALETTE)] for i, n in enumerate(dict.fromkeys(names))}


# --- pictures ---------------------------------------------------------------------------------------------------
def mask_overlay(image: np.ndarray, masks, colours: dict[str, tuple[int, int, int]], title: str) -> np.ndarray:
    """RGB image with each mask tinted and outlined in its part's colour, and a legend strip below."""
    import cv2

    img = image.astype(np.float32).copy()
    for m in masks:
        c = np.array(colours.get(m.label, (255, 255, 255)), dtype=np.float32)
        sel = m.mask.astype(bool)
        if sel.shape != img.shape[:2]:
            continue
        img[sel] = (1 - OVERLAY_ALPHA) * img[sel] + OVERLAY_ALPHA * c
    img = img.astype(np.uint8)
    for m in masks:
        sel = m.mask.astype(np.uint8)
        if sel.shape != img.shape[:2] or not sel.any():
            continue
        contours, _ = cv2.findContours(sel, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        lw = max(1, int(round(img.shape[1] / 320)))
        cv2.drawContours(img, contours, -1, (255, 255, 255), lw + 2)  # a white rim keeps the outline visible
        cv2.drawContours(img, contours, -1, colours.get(m.label, (255, 255, 255)), lw)
    h, w = img.shape[:2]
    scale = max(1, int(round(320 / w)))  # small renders are enlarged so the legend stays legible
    if scale > 1:
        img = cv2.resize(img, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
        w = w * scale
    f = w / 320.0  # legend text scales with the image, so it reads the same in the report's thumbnails
    row, font, thick = int(round(22 * f)), 0.45 * f, max(1, int(round(f)))
    labels = list(colours)
    panel = np.full((row * (len(labels) + 1) + int(4 * f), w, 3), 255, dtype=np.uint8)
    cv2.putText(panel, title, (int(6 * f), row - int(6 * f)), cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), thick,
                cv2.LINE_AA)
    for i, name in enumerate(labels):
        y0 = row * (i + 1)
        n = sum(int(np.count_nonzero(m.mask)) for m in masks if m.label == name)
        k = sum(1 for m in masks if m.label == name)
        cv2.rectangle(panel, (int(6 * f), y0 + int(4 * f)), (int(20 * f), y0 + int(18 * f)), colours[name], -1)
        cv2.putText(panel, f"{name}: {k} mask(s), {n} px", (int(26 * f), y0 + int(16 * f)),
                    cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), thick, cv2.LINE_AA)
    return np.vstack([img, panel])


def object_region(m, margin_m: float = PICTURE_MARGIN_M) -> np.ndarray:
    """Mask of the map points near the object: inside the labelled points' box (above the table) grown by
    ``margin_m``; everything above the table when nothing is labelled. Keeps pictures on the object."""
    from roboseg.runtime.mapping import DEFAULT_TABLE_MARGIN_M, TABLE_TOP_Z_M

    above = m.points[:, 2] > TABLE_TOP_Z_M + DEFAULT_TABLE_MARGIN_M
    lab = above & m.labelled_mask
    if np.count_nonzero(lab) < 3:
        return above
    lo = m.points[lab].min(axis=0) - margin_m
    hi = m.points[lab].max(axis=0) + margin_m
    return np.all((m.points >= lo) & (m.points <= hi), axis=1)


def draw_labelled_cloud(path: Path, m, colours: dict[str, tuple[int, int, int]], title: str,
                        rng: np.random.Generator | None = None) -> Path:
    """The map's points above the table, coloured by part (grey = unlabelled), from two viewpoints."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from roboseg.runtime.mapping import DEFAULT_TABLE_MARGIN_M, TABLE_TOP_Z_M

    rng = rng or np.random.default_rng(0)
    keep = object_region(m) & (m.points[:, 2] > TABLE_TOP_Z_M + DEFAULT_TABLE_MARGIN_M)
    pts, ids = m.points[keep], m.instance_ids[keep]
    names = m.part_of(ids)
    if len(pts) > CLOUD_PICTURE_POINTS:
        sel = rng.choice(len(pts), CLOUD_PICTURE_POINTS, replace=False)
        pts, names = pts[sel], names[sel]
    rgb = np.array([colours.get(n, UNLABELLED_RGB) if n else UNLABELLED_RGB for n in names], dtype=float) / 255.0
    fig = Figure(figsize=(10, 4.6))
    FigureCanvasAgg(fig)
    for k, (elev, azim, label) in enumerate(((30, -60, "front-left"), (60, 120, "from above, back-right"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=1.2, c=rgb.reshape(-1, 3), depthshade=False,
                       linewidths=0)
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.02)
            ax.set_xlim(mid[0] - half, mid[0] + half)
            ax.set_ylim(mid[1] - half, mid[1] + half)
            ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.set_zlabel("z [m]", fontsize=7)
        ax.tick_params(labelsize=6)
    handles = [fig.axes[0].plot([], [], "o", color=np.array(c) / 255.0, label=n)[0] for n, c in colours.items()]
    handles.append(fig.axes[0].plot([], [], "o", color=np.array(UNLABELLED_RGB) / 255.0, label="unlabelled")[0])
    fig.legend(handles=handles, loc="lower center", ncol=min(5, len(handles)), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


GRASP_PICTURE_TARGET = 20   # target-part candidates drawn
GRASP_PICTURE_OTHER = 15    # candidates on other parts / no part drawn


def draw_grasp_candidates(path: Path, m, proposal, selected: int | None, colours: dict[str, tuple[int, int, int]],
                          finger_depth_m: float, title: str) -> Path:
    """The object's cloud in part colours with gripper glyphs: target-part candidates (best first) in their part's
    colour, other candidates thin (grey when on no known part), the selected one thick black; two views."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from roboseg.grasping.render import gripper_glyph

    near = object_region(m)
    pts, names = m.points[near], m.part_of(m.instance_ids[near])
    if len(pts) > CLOUD_PICTURE_POINTS:
        sel = np.random.default_rng(0).choice(len(pts), CLOUD_PICTURE_POINTS, replace=False)
        pts, names = pts[sel], names[sel]
    rgb = np.array([colours.get(n, UNLABELLED_RGB) if n else UNLABELLED_RGB for n in names], float) / 255.0
    ranked = [i for i in proposal.ranked[:GRASP_PICTURE_TARGET]]
    others = [i for i in range(len(proposal.candidates)) if i not in set(proposal.ranked)][:GRASP_PICTURE_OTHER]
    fig = Figure(figsize=(10, 4.8))
    FigureCanvasAgg(fig)
    lo, hi = (pts.min(axis=0), pts.max(axis=0)) if len(pts) else (np.zeros(3), np.ones(3) * 0.1)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.03) * 1.25
    for k, (elev, azim, label) in enumerate(((30, -60, "front-left"), (70, 30, "from above"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.8, c=rgb.reshape(-1, 3), alpha=0.35, depthshade=False,
                       linewidths=0)
        for i in others + ranked + ([selected] if selected is not None else []):
            g = proposal.candidates[i]
            line = gripper_glyph(g, finger_depth_m)
            if i == selected:
                colour, lw = "black", 3.2
            else:
                colour = np.array(colours.get(g.part, (140, 140, 140)) if g.part else (150, 150, 150)) / 255.0
                lw = 1.3 if i in ranked else 0.6
            ax.plot(line[:, 0], line[:, 1], line[:, 2], color=colour, linewidth=lw)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(max(mid[2] - half, -0.01), max(mid[2] - half, -0.01) + 2 * half)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.set_zlabel("z [m]", fontsize=7)
        ax.tick_params(labelsize=6)
    ax0 = fig.axes[0]
    handles = [ax0.plot([], [], color=np.array(c) / 255.0, lw=2, label=f"candidate on {n}")[0]
               for n, c in colours.items()]
    handles.append(ax0.plot([], [], color=(0.6, 0.6, 0.6), lw=2, label="candidate on no known part")[0])
    if selected is not None:
        handles.append(ax0.plot([], [], color="black", lw=3.2, label="selected (executed)")[0])
    fig.legend(handles=handles, loc="lower center", ncol=min(4, len(handles)), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


# --- artefacts --------------------------------------------------------------------------------------------------
def write_run_artefacts(ctx, data: dict, result: dict) -> Path:
    """Grasp files and pictures, keyframe overlays, the labelled cloud picture and ``report.html``."""
    from roboseg.runtime.grasping import GRASP_PICTURE_FILE, write_grasps
    from roboseg.sim.snapshot import write_rgb_png

    out = ctx.run_dir
    parts = list(data.get("parts") or [])
    colours = part_colours(parts)
    prop, outcome, m = data.get("proposal"), data.get("outcome"), data.get("map")
    attempts = result.get("attempts", [])
    if prop is not None:
        selected = outcome.index if outcome is not None else None
        for role, p in write_grasps(out, prop, selected, attempts).items():
            ctx.add_artefact(role, p)
        if m is not None and ctx.cfg.grasp.picture_top_k > 0:
            title = (f"{len(prop.candidates)} candidates ({prop.proposer}), {len(prop.ranked)} on "
                     f"{result.get('target_parts')}; selected: "
                     f"{prop.candidates[selected].part if selected is not None else 'none'}")
            try:
                ctx.add_artefact("grasps_picture", draw_grasp_candidates(
                    out / GRASP_PICTURE_FILE, m, prop, selected, part_colours(parts or m.part_names()),
                    ctx.cfg.grasp.gripper.finger_depth_m, title))
            except Exception:  # noqa: BLE001
                log.exception("grasp picture failed")
    kf_files = []
    if ctx.keyframes is not None:
        sim = " (simulated segmenter)" if ctx.keyframes.simulated else ""
        for k, image, masks in ctx.keyframes.kept():
            p = out / KEYFRAME_DIR / f"kf_{k:03d}.png"
            p.parent.mkdir(parents=True, exist_ok=True)
            write_rgb_png(p, mask_overlay(image, masks, colours, f"keyframe {k}: {ctx.keyframes.name}{sim}"))
            kf_files.append(p)
        if kf_files:
            ctx.add_artefact("keyframes", out / KEYFRAME_DIR)
    if m is not None:
        try:  # the mapper's own picture (colour per instance) next to its files
            from roboseg.mapping.export import PICTURE_FILE, render_map_picture

            ctx.add_artefact("map_picture", render_map_picture(m, out / "map" / PICTURE_FILE))
        except Exception:  # noqa: BLE001
            log.exception("map picture failed")
        try:
            ctx.add_artefact("labelled_cloud", draw_labelled_cloud(
                out / CLOUD_PICTURE, m, part_colours(parts or m.part_names()),
                f"part-labelled map: {len(m)} points, {int(np.count_nonzero(m.labelled_mask))} labelled"))
        except Exception:  # noqa: BLE001
            log.exception("labelled-cloud picture failed")
    page = out / REPORT_FILE
    page.write_text(render_html(result, data, kf_files, out))
    ctx.add_artefact("report", page)
    return page


# --- HTML -------------------------------------------------------------------------------------------------------
CSS = """
body{font-family:Helvetica,Arial,sans-serif;margin:24px auto;max-width:1100px;color:#222;line-height:1.35}
h1{font-size:22px;margin:0 0 4px} h2{font-size:17px;border-bottom:1px solid #ddd;padding-bottom:3px;margin-top:28px}
.verdict{padding:12px 16px;border-radius:6px;font-size:18px;margin:12px 0}
.success{background:#e3f4e1;border:2px solid #2e7d32}.failure{background:#fde7e7;border:2px solid #c62828}
.interrupted,.crashed{background:#fff3d6;border:2px solid #b26a00}
.sim{background:#eef3fb;border:1px solid #8aa6d6;padding:6px 10px;border-radius:4px;font-size:13px}
table{border-collapse:collapse;font-size:13px;margin:6px 0} td,th{border:1px solid #ddd;padding:3px 7px;text-align:left}
th{background:#f4f4f4} .kv td:first-child{font-weight:bold;background:#fafafa;width:190px}
.grid{display:flex;flex-wrap:wrap;gap:10px} .grid img{max-width:340px;border:1px solid #ccc}
img.view{width:320px;image-rendering:pixelated;border:1px solid #ccc}
.scroll{overflow-x:auto;border:1px solid #ccc} .scroll img{max-width:none;height:560px}
img.wide{max-width:100%;border:1px solid #ccc} .ok{color:#2e7d32;font-weight:bold} .bad{color:#c62828;font-weight:bold}
.bar{background:#7aa6d8;height:12px;display:inline-block} .chip{display:inline-block;padding:1px 8px;border-radius:10px;
margin:2px;font-size:13px;color:#fff} .muted{color:#777;font-size:12px} code{background:#f4f4f4;padding:0 3px}
"""


def _e(x) -> str:
    return html.escape("" if x is None else str(x))


def _yesno(v) -> str:
    if v is None:
        return '<span class="muted">not judged</span>'
    return '<span class="ok">yes</span>' if v else '<span class="bad">no</span>'


def _img(src: Path | str, out: Path, cls: str = "wide", alt: str = "") -> str:
    p = Path(src)
    rel = p.relative_to(out) if p.is_absolute() else p
    if not (out / rel).exists():
        return f'<p class="muted">({_e(rel)} was not produced)</p>'
    return f'<img class="{cls}" src="{_e(rel.as_posix())}" alt="{_e(alt or rel.name)}">'


def _touched(touched: dict, result: dict) -> str:
    """{'left': [1], 'right': [1]} -> 'left: mug handle; right: mug handle' (library part names from the twin)."""
    names = (result.get("ground_truth") or {}).get("parts") or []
    side = []
    for k in ("left", "right"):
        idx = touched.get(k) or []
        side.append(f"{k}: " + (", ".join(names[i] if 0 <= i < len(names) else str(i) for i in idx) or "nothing"))
    return "; ".join(side)


def render_html(result: dict, data: dict, kf_files: list[Path], out: Path) -> str:
    status = result.get("status", "failure")
    colours = part_colours(list(data.get("parts") or []))
    sel = result.get("selected_grasp") or {}
    verdict = {"success": "SUCCESS: the object was lifted by the requested part",
               "failure": "FAILURE", "interrupted": "INTERRUPTED by the operator",
               "crashed": "CRASHED (a bug; see log.txt)"}.get(status, status.upper())
    h: list[str] = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
                    f"<title>RoboSeg run: {_e(result.get('task'))}</title><style>{CSS}</style></head><body>"]
    h.append(f"<h1>RoboSeg run &mdash; &ldquo;{_e(result.get('task'))}&rdquo;</h1>")
    h.append(f"<div class='muted'>object <b>{_e(result.get('object'))}</b>, seed {_e(result.get('seed'))}, "
             f"profile {_e(result.get('profile'))}, {result.get('timings_s', {}).get('total', 0):.0f} s</div>")
    h.append(f"<div class='verdict {status}'><b>{_e(verdict)}</b><br>"
             f"physical success (lifted and held): {_yesno(result.get('physical_success'))} &nbsp; "
             f"part success (fingers on the requested part): {_yesno(result.get('part_success'))}")
    if result.get("failure_reason"):
        h.append(f"<br>why: {_e(result['failure_reason'])}")
    h.append("</div>")
    if result.get("simulated"):
        be = result.get("backends") or {}
        h.append("<div class='sim'>Simulated run in the MuJoCo digital twin. Stand-ins: discoverer "
                 f"<b>{_e(be.get('discoverer'))}</b>{' (simulated)' if be.get('discoverer_simulated') else ''}, "
                 f"segmenter <b>{_e(be.get('segmenter'))}</b>"
                 f"{' (ground truth through a noise model)' if be.get('segmenter') == 'sim' else ''}; "
                 "lift and part success judged from the twin's ground truth (object pose, finger contacts).</div>")
    # summary
    disc = result.get("discovery") or {}
    res = result.get("resolution") or {}
    rows = [("task", result.get("task")), ("target part(s)", ", ".join(result.get("target_parts") or []) or "-"),
            ("resolution", f"{res.get('resolver', '-')}/{res.get('method', '-')}: {res.get('reason', '-')}"),
            ("judged against", ", ".join(result.get("judge_parts") or []) or "-"),
            ("selected grasp", (f"{sel.get('part')} (score {sel.get('score')}, {sel.get('proposer')}, rank "
                                f"{sel.get('rank')} of round {sel.get('round')}, width "
                                f"{1000 * (sel.get('width_m') or 0):.0f} mm)") if sel else "none"),
            ("attempts", f"{result.get('n_attempts', 0)} candidate(s) tried"),
            ("grasp rounds", result.get("grasp_rounds"))]
    h.append("<h2>Summary</h2><table class='kv'>" +
             "".join(f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in rows) + "</table>")
    # first view
    h.append("<h2>1. First view and discovered parts</h2><div class='grid' style='align-items:flex-start'>")
    h.append(_img(out / "first_frame.png", out, "view", "first frame"))
    chips = "".join(f"<span class='chip' style='background:rgb{colours.get(p, (120, 120, 120))}'>{_e(p)}</span>"
                    for p in disc.get("parts", []))
    h.append(f"<div><p>object: <b>{_e(disc.get('object', '-'))}</b> (by {_e(disc.get('backend', '-'))}"
             f"{', simulated stand-in' if disc.get('simulated') else ''})</p><p>parts: {chips or '-'}</p>")
    if disc.get("fallback_used"):
        h.append(f"<p class='bad'>fallback used: {_e(disc.get('reason'))}</p>")
    for f in result.get("discovery_failures") or []:
        h.append(f"<p class='muted'>failed attempt: {_e(f)}</p>")
    h.append("</div></div>")
    # keyframes
    h.append("<h2>2. Keyframes: the segmenter's masks the map voted with</h2>")
    if kf_files:
        h.append("<div class='grid'>" + "".join(_img(p, out, "", p.stem) for p in kf_files) + "</div>")
    else:
        h.append("<p class='muted'>no keyframe was segmented</p>")
    # map
    h.append("<h2>3. Part-labelled map</h2>")
    h.append(_img(out / CLOUD_PICTURE, out))
    mp = result.get("map") or {}
    if mp:
        h.append(f"<p>{mp.get('points')} points, {mp.get('labelled_points')} labelled. Instance table:</p>"
                 "<table><tr><th>id</th><th>part</th><th>votes</th><th>voxels</th></tr>" +
                 "".join(f"<tr><td>{i['id']}</td><td>{_e(i['part'])}</td><td>{i['votes']}</td>"
                         f"<td>{i['voxels']}</td></tr>" for i in mp.get("instances", [])) + "</table>")
    cov = result.get("coverage") or {}
    if cov:
        h.append("<p>coverage of the target parts (labelled points above the table): " +
                 ", ".join(f"{_e(k)}: <b>{v}</b>" for k, v in cov.items()) + "</p>")
    scans = result.get("scans") or []
    if scans:
        h.append("<table><tr><th>scan</th><th>around</th><th>views</th><th>frames</th><th>motion [s]</th>"
                 "<th>wall [s]</th></tr>" +
                 "".join(f"<tr><td>{_e(s['kind'])}</td><td>{_e(s.get('part') or 'object')}</td><td>{s['views']}"
                         f"</td><td>{s['frames']}</td><td>{s['duration_s']:.1f}</td><td>{s['wall_s']:.1f}</td></tr>"
                         for s in scans) + "</table>")
    ms = result.get("mapper_status") or {}
    if ms:
        shown = [("pose source", ms.get("pose_source")),
                 ("frames fused / dropped / skipped", f"{ms.get('frames_fused')} / {ms.get('frames_dropped')} / "
                                                      f"{ms.get('frames_skipped')}"),
                 ("keyframes voted / dropped / failed", f"{ms.get('keyframes_done')} / {ms.get('keyframes_dropped')}"
                                                        f" / {ms.get('keyframes_failed')}"),
                 ("mean integration / segmenter / voting", f"{ms.get('mean_integration_ms', 0):.0f} / "
                                                           f"{ms.get('mean_segment_ms', 0):.0f} / "
                                                           f"{ms.get('mean_voting_ms', 0):.0f} ms"),
                 ("last warning", ms.get("last_warning") or "none")]
        h.append("<table class='kv'>" + "".join(f"<tr><td>mapper: {_e(k)}</td><td>{_e(v)}</td></tr>"
                                                for k, v in shown) + "</table>")
    # grasps
    h.append("<h2>4. Grasp candidates and attempts</h2>")
    h.append(_img(out / "grasps.png", out))
    g = result.get("grasp") or {}
    if g:
        h.append(f"<p>{g.get('n_candidates')} candidates by {_e(g.get('proposer'))}, share on a known part "
                 f"{float(g.get('coverage') or 0):.2f}, {g.get('ranked_target_candidates')} on the target part(s); "
                 f"the unfiltered top-1 candidate was on {_e(g.get('top1_part') or 'no known part')}.</p>")
    att = result.get("attempts") or []
    if att:
        h.append("<table><tr><th>round</th><th>rank</th><th>candidate</th><th>part</th><th>score</th>"
                 "<th>outcome</th><th>why</th><th>plan [s]</th><th>execute [s]</th></tr>")
        for a in att:
            cls = "ok" if a["outcome"] == "lifted" else ("bad" if a["outcome"] != "planned" else "")
            h.append(f"<tr><td>{a['round']}</td><td>{a['rank']}</td><td>{a['index']}</td><td>{_e(a['part'])}</td>"
                     f"<td>{a['score']:.3f}</td><td class='{cls}'>{_e(a['outcome'])}</td>"
                     f"<td>{_e(a['reason'])}</td><td>{a['planning_s']:.2f}</td><td>{a['execution_s']:.1f}</td></tr>")
        h.append("</table>")
    v = result.get("verification") or {}
    if v:
        rise = v.get("object_rise_m")
        h.append(f"<p>lift check: {_e(v.get('reason'))}" +
                 (f"; object rose {1000 * rise:.0f} mm of {1000 * (v.get('lift_height_m') or 0):.0f} mm"
                  if rise is not None else "") +
                 (f"; fingers touched: {_e(_touched(v.get('touched_parts'), result))}" if v.get("touched_parts")
                  else "") +
                 "</p>")
    # timings
    t = dict(result.get("timings_s") or {})
    total = t.pop("total", 0.0) or 1e-9
    h.append("<h2>5. Timings (wall clock)</h2><table><tr><th>stage</th><th>s</th><th></th></tr>")
    for k, s in t.items():
        h.append(f"<tr><td>{_e(k)}</td><td>{s:.1f}</td><td><span class='bar' "
                 f"style='width:{max(1, int(300 * s / total))}px'></span></td></tr>")
    h.append(f"<tr><th>total</th><th>{total:.1f}</th><th></th></tr></table>")
    # tree
    h.append("<h2>6. Task tree, last tick</h2><p class='muted'>green succeeded, red failed, yellow running, white "
             "never ticked. Step through every tick with <code>roboseg tree replay "
             f"{_e(out)}</code>.</p>")
    h.append("<div class='scroll'>" + _img(out / "tree_final.svg", out, "", "tree, last tick") + "</div>")
    files = [f for f in ("result.json", "config.yaml", "log.txt", "ticks.jsonl", "tree.svg", "grasps.json",
                         "grasp_stats.json", "map/cloud.ply", "map/instances.json", "map/instance_cloud.ply")
             if (out / f).exists()]
    h.append("<h2>Files</h2><p>" + " &middot; ".join(f"<a href='{_e(f)}'>{_e(f)}</a>" for f in files) + "</p>")
    h.append("</body></html>")
    return "\n".join(h)
