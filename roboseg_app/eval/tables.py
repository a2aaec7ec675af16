"""A table that renders both as Markdown and as HTML from one list of rows, so both carry the same numbers."""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field

DASH = "–"


def fmt(v, digits: int = 3) -> str:
    """A cell: floats to ``digits`` decimals, None/NaN as a dash, booleans as yes/no."""
    if v is None:
        return DASH
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return DASH
        if math.isinf(v):
            return "∞"
        return f"{v:.{digits}f}"
    if isinstance(v, (list, tuple)):
        return ", ".join(fmt(x, digits) for x in v) or DASH
    return str(v)


def pm(stat: dict | None, digits: int = 3) -> str:
    """``mean ± std`` of a :func:`roboseg_app.eval.stats.mean_std` result (just the mean for n = 1)."""
    if not stat or not stat.get("n"):
        return DASH
    if stat["n"] == 1:
        return fmt(stat["mean"], digits)
    return f"{fmt(stat['mean'], digits)} ± {fmt(stat['std'], digits)}"


def _cell_html(c: str) -> str:
    """A cell as HTML: ``**text**`` (a total row in Markdown) becomes bold."""
    if len(c) > 4 and c.startswith("**") and c.endswith("**"):
        return f"<b>{html.escape(c[2:-2])}</b>"
    return html.escape(c)


@dataclass
class Table:
    """title; columns; rows of already formatted cells (strings); an optional note under the table."""

    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    note: str = ""
    key: str = ""  # name in eval.json / anchor in the page

    def add(self, *cells) -> None:
        if len(cells) != len(self.columns):
            raise ValueError(f"table {self.title!r}: {len(cells)} cells for {len(self.columns)} columns")
        self.rows.append([c if isinstance(c, str) else fmt(c) for c in cells])

    def to_markdown(self) -> str:
        def esc(s: str) -> str:
            return s.replace("|", "\\|").replace("\n", " ")

        lines = [f"**{self.title}**", "", "| " + " | ".join(esc(c) for c in self.columns) + " |",
                 "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in self.rows]
        if not self.rows:
            lines.append("| " + " | ".join(["(none)"] + [""] * (len(self.columns) - 1)) + " |")
        if self.note:
            lines += ["", f"_{self.note}_"]
        return "\n".join(lines) + "\n"

    def to_html(self) -> str:
        head = "".join(f"<th>{html.escape(c)}</th>" for c in self.columns)
        body = "".join("<tr>" + "".join(f"<td>{_cell_html(c)}</td>" for c in r) + "</tr>" for r in self.rows)
        if not self.rows:
            body = f"<tr><td colspan='{len(self.columns)}'>(none)</td></tr>"
        note = f"<p class='note'>{html.escape(self.note)}</p>" if self.note else ""
        anchor = f" id='{html.escape(self.key)}'" if self.key else ""
        return (f"<div class='table'{anchor}><p class='caption'>{html.escape(self.title)}</p>"
                f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}</div>")

    def to_dict(self) -> dict:
        return {"title": self.title, "columns": self.columns, "rows": self.rows, "note": self.note}
