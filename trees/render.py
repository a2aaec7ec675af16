"""Tree pictures and text: structure, statuses of one tick, the tick log (``ticks.jsonl``) and its replay.

The structure of a tree is a flat list of nodes in pre-order, each with a stable id (the child-index path from the
root: ``0``, ``0.1``, ``0.1.3``), so a recorded run can be drawn again without rebuilding its tree. A status map is
``{id: (status, feedback)}`` with status one of SUCCESS / FAILURE / RUNNING / INVALID.

``ticks.jsonl``: the first line is ``{"kind": "structure", "nodes": [...]}``; then one line per tick,
``{"kind": "tick", "tick": n, "t": s, "root": status, "tip": id, "nodes": {id: [status, feedback]}}``
where nodes that were never ticked (INVALID, no feedback) are left out. A last ``{"kind": "end", ...}`` line says
how the run ended.
"""

from __future__ import annotations

import json
import textwrap
from collections.abc import Iterator
from pathlib import Path

import py_trees

STRUCTURE, TICK, END = "structure", "tick", "end"
STATUS_NAMES = ("SUCCESS", "FAILURE", "RUNNING", "INVALID")
FILL = {"SUCCESS": "#a8e0a0", "FAILURE": "#f4a3a3", "RUNNING": "#fde28a", "INVALID": "#ffffff"}
BORDER = {"SUCCESS": "#2e7d32", "FAILURE": "#c62828", "RUNNING": "#b28704", "INVALID": "#9e9e9e"}
SHAPE = {"sequence": "box", "selector": "octagon", "parallel": "parallelogram", "decorator": "ellipse",
         "behaviour": "box"}
ASCII_GLYPH = {"sequence": "[-]", "selector": "[o]", "parallel": "[||]", "decorator": "-^-", "behaviour": "-->"}
STATUS_MARK = {"SUCCESS": "[+]", "FAILURE": "[x]", "RUNNING": "[*]", "INVALID": "[ ]"}
# Feedback shown in a picture's node label, characters (full text stays in the log and the text view).
LABEL_FEEDBACK_CHARS = 90
LABEL_WRAP = 34


def node_kind(node: py_trees.behaviour.Behaviour) -> str:
    if isinstance(node, py_trees.composites.Sequence):
        return "sequence"
    if isinstance(node, py_trees.composites.Selector):
        return "selector"
    if isinstance(node, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator"
    return "behaviour"


def walk(root: py_trees.behaviour.Behaviour) -> Iterator[tuple[str, str | None, py_trees.behaviour.Behaviour]]:
    """(id, parent id, node) in pre-order."""
    stack: list[tuple[str, str | None, py_trees.behaviour.Behaviour]] = [("0", None, root)]
    while stack:
        nid, parent, node = stack.pop()
        yield nid, parent, node
        for i in reversed(range(len(node.children))):
            stack.append((f"{nid}.{i}", nid, node.children[i]))


def structure(root: py_trees.behaviour.Behaviour) -> list[dict]:
    """The tree as a flat pre-order list of nodes (id, parent, name, kind, class, summary, blackboard keys)."""
    out = []
    for nid, parent, node in walk(root):
        out.append({"id": nid, "parent": parent, "name": node.name, "kind": node_kind(node),
                    "type": type(node).__name__, "summary": getattr(node, "SUMMARY", ""),
                    "reads": list(getattr(node, "READS", ())), "writes": list(getattr(node, "WRITES", ()))})
    return out


def statuses(root: py_trees.behaviour.Behaviour) -> dict[str, tuple[str, str]]:
    """{id: (status, feedback)} of a live tree now."""
    return {nid: (node.status.value, node.feedback_message or "") for nid, _p, node in walk(root)}


# --- text -------------------------------------------------------------------------------------------------------
def text_tree(nodes: list[dict], status: dict[str, tuple[str, str]] | None = None, *,
              feedback: bool = True) -> str:
    """An indented ASCII tree; with ``status``, each line ends with the node's status and feedback."""
    depth = {n["id"]: n["id"].count(".") for n in nodes}
    lines = []
    for n in nodes:
        pad = "    " * depth[n["id"]]
        line = f"{pad}{ASCII_GLYPH[n['kind']]} {n['name']}"
        if status is not None:
            st, fb = status.get(n["id"], ("INVALID", ""))
            line = f"{STATUS_MARK[st]} {line}"
            if st != "INVALID":
                line += f"  {st}"
            if feedback and fb:
                line += f" -- {fb}"
        lines.append(line)
    if status is not None:
        lines.append("")
        lines.append("[+] success  [x] failure  [*] running  [ ] not ticked")
    return "\n".join(lines)


# --- pictures -------------------------------------------------------------------------------------------------
def _label(n: dict, st: str | None, fb: str) -> str:
    glyph = {"sequence": "\u2192 ", "selector": "? ", "parallel": "\u21c9 ", "decorator": "", "behaviour": ""}
    title = glyph[n["kind"]] + n["name"]
    parts = [title]
    if st is None and n.get("summary"):
        parts.append(n["summary"])
    if st is not None and st != "INVALID":
        parts.append(st)
    if st is not None and fb:
        text = fb if len(fb) <= LABEL_FEEDBACK_CHARS else fb[:LABEL_FEEDBACK_CHARS - 1] + "\u2026"
        parts.append(text)
    wrapped = []
    for p in parts:
        wrapped.extend(textwrap.wrap(p, LABEL_WRAP) or [""])
    return "\n".join(wrapped)


def dot_graph(nodes: list[dict], status: dict[str, tuple[str, str]] | None = None, *, title: str = ""):
    """A pydot graph of the tree; nodes filled by status when ``status`` is given."""
    import pydot

    g = pydot.Dot(graph_type="digraph", rankdir="TB", ordering="out", bgcolor="white", nodesep="0.25",
                  ranksep="0.45", fontname="Helvetica")
    if title:
        g.set_label(title)
        g.set_labelloc("t")
        g.set_fontsize("18")
    g.set_node_defaults(fontname="Helvetica", fontsize="10")
    for n in nodes:
        st, fb = (status.get(n["id"], ("INVALID", "")) if status is not None else (None, ""))
        key = st or "INVALID"
        style = "filled,rounded" if n["kind"] == "behaviour" else "filled"
        if n["kind"] == "decorator":
            style = "filled,dashed"
        g.add_node(pydot.Node(f'"{n["id"]}"', label=_label(n, st, fb), shape=SHAPE[n["kind"]], style=style,
                              fillcolor=FILL[key] if st is not None else ("#e8eef7" if n["kind"] != "behaviour"
                                                                          else "#ffffff"),
                              color=BORDER[key] if st is not None else "#5c6b7a",
                              penwidth="2" if st in ("FAILURE", "RUNNING") else "1"))
    for n in nodes:
        if n["parent"] is not None:
            g.add_edge(pydot.Edge(f'"{n["parent"]}"', f'"{n["id"]}"', color="#5c6b7a", arrowsize="0.6"))
    if status is not None:
        legend = pydot.Cluster("legend", label="status", fontsize="10", color="#bbbbbb")
        for name in STATUS_NAMES:
            legend.add_node(pydot.Node(f'"legend_{name}"', label=name if name != "INVALID" else "not ticked",
                                       shape="box", style="filled,rounded", fillcolor=FILL[name],
                                       color=BORDER[name], fontsize="9"))
        g.add_subgraph(legend)
    return g


def render(nodes: list[dict], path: str | Path | None, fmt: str, status: dict | None = None, *,
           title: str = "") -> str | bytes:
    """Render to ``fmt`` (svg, png, dot or ascii); write ``path`` when given; return the content."""
    if fmt == "ascii":
        out: str | bytes = text_tree(nodes, status) + "\n"
    else:
        g = dot_graph(nodes, status, title=title)
        if fmt == "dot":
            out = g.to_string()
        elif fmt in ("svg", "png"):
            out = g.create(format=fmt)
        else:
            raise ValueError(f"unknown format {fmt!r}; valid: svg, png, dot, ascii")
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(out, bytes):
            p.write_bytes(out)
        else:
            p.write_text(out)
    return out


# --- tick log -----------------------------------------------------------------------------------------------------
class TickLog:
    """Appends the structure and every tick's statuses to ``ticks.jsonl`` (line-buffered, flushed per tick)."""

    def __init__(self, path: str | Path, root: py_trees.behaviour.Behaviour):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.root = root
        self.nodes = structure(root)
        self._by_id = {nid: node for nid, _p, node in walk(root)}
        self._f = open(self.path, "w", buffering=1)
        self._f.write(json.dumps({"kind": STRUCTURE, "root": root.name, "nodes": self.nodes}) + "\n")
        self.count = 0

    def record(self, tick: int, t: float, tip: py_trees.behaviour.Behaviour | None) -> None:
        nodes = {}
        tip_id = None
        for nid, node in self._by_id.items():
            st, fb = node.status.value, node.feedback_message or ""
            if node is tip:
                tip_id = nid
            if st == "INVALID" and not fb:
                continue
            nodes[nid] = [st, fb]
        self._f.write(json.dumps({"kind": TICK, "tick": tick, "t": round(t, 3), "root": self.root.status.value,
                                  "tip": tip_id, "nodes": nodes}) + "\n")
        self.count += 1

    def end(self, **info) -> None:
        self._f.write(json.dumps({"kind": END, **info}) + "\n")
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


class Replay:
    """A recorded run: its structure and ticks, from ``ticks.jsonl`` (a run folder or the file)."""

    def __init__(self, path: str | Path):
        p = Path(path)
        if p.is_dir():
            p = p / "ticks.jsonl"
        if not p.exists():
            raise FileNotFoundError(f"{p}: no tick log (ticks.jsonl is written by `roboseg run`)")
        self.path = p
        self.nodes: list[dict] = []
        self.ticks: list[dict] = []
        self.end: dict | None = None
        with open(p) as f:
            for k, line in enumerate(f):
                line = line.strip()
                if not line:
                    continue
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    if k == 0:
                        raise ValueError(f"{p}: first line is not JSON") from None
                    break  # a run killed mid-write leaves a partial last line
                kind = rec.get("kind")
                if kind == STRUCTURE:
                    self.nodes = rec["nodes"]
                elif kind == TICK:
                    self.ticks.append(rec)
                elif kind == END:
                    self.end = rec
        if not self.nodes:
            raise ValueError(f"{p}: no tree structure line")
        self.names = {n["id"]: n["name"] for n in self.nodes}

    def __len__(self) -> int:
        return len(self.ticks)

    def status_at(self, tick: int | None = None) -> dict[str, tuple[str, str]]:
        """{id: (status, feedback)} at tick ``tick`` (default: the last one); ticks count from 0."""
        if not self.ticks:
            return {}
        rec = self._tick(tick)
        return {nid: (v[0], v[1]) for nid, v in rec["nodes"].items()}

    def _tick(self, tick: int | None) -> dict:
        if tick is None:
            return self.ticks[-1]
        if not 0 <= tick < len(self.ticks):
            raise IndexError(f"tick {tick} out of range: the log has ticks 0..{len(self.ticks) - 1}")
        return self.ticks[tick]

    def changes(self) -> Iterator[tuple[int, float, str, str, str, str]]:
        """(tick, t, node id, old status, new status, feedback) for every status change, in order."""
        prev: dict[str, str] = {}
        for rec in self.ticks:
            for nid, (st, fb) in rec["nodes"].items():
                if prev.get(nid, "INVALID") != st:
                    yield rec["tick"], rec["t"], nid, prev.get(nid, "INVALID"), st, fb
                    prev[nid] = st
            for nid in list(prev):
                if nid not in rec["nodes"] and prev[nid] != "INVALID":
                    yield rec["tick"], rec["t"], nid, prev[nid], "INVALID", ""
                    prev[nid] = "INVALID"

    def first_tick_where(self, name: str, status: str) -> int | None:
        ids = [n["id"] for n in self.nodes if n["name"] == name]
        for rec in self.ticks:
            if any(rec["nodes"].get(i, ["INVALID"])[0] == status for i in ids):
                return rec["tick"]
        return None
