"""Trial tables and chart: ``summary.md``, ``summary.csv`` and ``summary.png`` in a trial folder."""

from __future__ import annotations

import textwrap
from pathlib import Path

from roboseg.runtime.trials import (ConditionRow, RESULTS_FILE, TrialPlan, csv_table, markdown_table, read_results,
                                    summarise)

SUMMARY_MD, SUMMARY_CSV, SUMMARY_PNG = "summary.md", "summary.csv", "summary.png"
BAR_COLOURS = {"physical success": "#4e79a7", "part success": "#f28e2b", "both": "#59a14f"}
LABEL_WRAP = 34


def draw_chart(path: Path, rows: list[ConditionRow], title: str) -> Path:
    """Grouped horizontal bars per condition (physical, part, both), each bar labelled k/n."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(rows)
    fig = Figure(figsize=(10, 1.2 + 0.75 * n))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    h = 0.26
    for k, (name, colour) in enumerate(BAR_COLOURS.items()):
        vals = [r.rate((r.physical, r.part, r.both)[k]) for r in rows]
        ys = [i + (k - 1) * h for i in range(n)]
        ax.barh(ys, [100 * v for v in vals], height=h, color=colour, label=name)
        for y, r, v in zip(ys, rows, vals):
            cnt = (r.physical, r.part, r.both)[k]
            if r.trials:
                ax.text(100 * v + 1, y, f"{cnt}/{r.trials}", va="center", fontsize=7)
    for i, r in enumerate(rows):
        if not r.trials:
            ax.text(1, i, "no trial run" + (f" ({r.skipped} skipped)" if r.skipped else ""), va="center",
                    fontsize=8, color="0.4", style="italic")
    ax.set_yticks(range(n))
    ax.set_yticklabels(["\n".join(textwrap.wrap(f"{r.condition}. {r.label}", LABEL_WRAP)) for r in rows],
                       fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 112)
    ax.set_xlabel("share of trials [%]")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def write_summary(out_dir: str | Path, plan: TrialPlan | None = None) -> tuple[str, list[ConditionRow]]:
    """Tables and chart from ``results.jsonl``; returns the Markdown table and the rows."""
    out = Path(out_dir)
    results = read_results(out / RESULTS_FILE)
    rows = summarise(plan, results)
    md = markdown_table(rows)
    tot = sum(r.trials for r in rows)
    both = sum(r.both for r in rows)
    title = f"{len(rows)} conditions, {tot} trials: both physical and part success in {both}/{tot}"
    (out / SUMMARY_MD).write_text(f"# Trial results\n\n{title}\n\n{md}")
    (out / SUMMARY_CSV).write_text(csv_table(rows))
    if rows:
        draw_chart(out / SUMMARY_PNG, rows, title)
    return md, rows
