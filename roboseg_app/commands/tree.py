"""``roboseg tree``: the task tree without any robot (``render``), and a recorded run tick by tick (``replay``).

- ``roboseg tree render [--format svg|png|dot|ascii] [--out PATH]``: the tree the current config builds (bounds,
  proposers, discovery attempts); no device is touched.
- ``roboseg tree replay RUN_DIR [--tick N] [--format ...] [--out PATH]``: every node's status and feedback at tick
  N (default: the last tick) from ``RUN_DIR/ticks.jsonl``, as text and as a picture with nodes coloured by status;
  ``--changes`` lists every status change with its tick; ``--step`` walks through the changes one by one.
"""

from __future__ import annotations

import sys
from pathlib import Path

from roboseg.errors import ConfigError

FORMATS = ("svg", "png", "dot", "ascii")


def _render(args) -> int:
    from roboseg_app.config import config_from_args
    from trees.builder import build_task_tree
    from trees.render import render, structure

    cfg = config_from_args(args)
    nodes = structure(build_task_tree(cfg, ctx=None))
    if args.format in ("ascii", "dot") and args.out is None:
        sys.stdout.write(render(nodes, None, args.format))
        return 0
    out = Path(args.out or f"tree.{args.format}")
    render(nodes, out, args.format, title="RoboSeg task tree")
    print(f"wrote {out} ({len(nodes)} nodes)")
    return 0


def _replay_obj(run_dir: str):
    from trees.render import Replay

    try:
        return Replay(run_dir)
    except (FileNotFoundError, ValueError) as exc:
        raise ConfigError(str(exc)) from None


def _changes_text(rep) -> list[str]:
    lines = []
    for tick, t, nid, old, new, fb in rep.changes():
        lines.append(f"tick {tick:5d}  {t:8.2f} s  {rep.names.get(nid, nid):40s} {old:>8s} -> {new:8s}"
                     + (f"  {fb}" if fb and new in ("SUCCESS", "FAILURE") else ""))
    return lines


def _replay(args) -> int:
    from trees.render import render, text_tree

    rep = _replay_obj(args.run_dir)
    if not rep.ticks:
        raise ConfigError(f"{rep.path}: the log has a tree but no tick (the run stopped before ticking)")
    if args.changes:
        print("\n".join(_changes_text(rep)))
        return 0
    if args.step:
        return _step(rep)
    try:
        status = rep.status_at(args.tick)
    except IndexError as exc:
        raise ConfigError(str(exc)) from None
    tick = len(rep.ticks) - 1 if args.tick is None else args.tick
    rec = rep.ticks[tick]
    head = f"tick {tick} of {len(rep.ticks) - 1} (t = {rec['t']:.2f} s), root {rec['root']}"
    if rep.end and tick == len(rep.ticks) - 1:
        head += f"; run ended {rep.end.get('status')}: {rep.end.get('failure_reason') or 'task done'}"
    print(head)
    print(text_tree(rep.nodes, status))
    fmt = args.format if args.format != "ascii" else None
    if fmt is not None:
        out = Path(args.out) if args.out else Path(args.run_dir) / f"replay_tick_{tick:05d}.{fmt}"
        render(rep.nodes, out, fmt, status, title=head)
        print(f"picture: {out}")
    return 0


def _step(rep) -> int:
    """Walk through the status changes: Enter = next tick with a change, q = quit (prints all when not a TTY)."""
    from trees.render import text_tree

    ticks = sorted({c[0] for c in rep.changes()})
    interactive = sys.stdin.isatty()
    for k, tick in enumerate(ticks):
        print(f"\n=== tick {tick} ({k + 1}/{len(ticks)} with a change) ===")
        print(text_tree(rep.nodes, rep.status_at(tick)))
        if interactive and k + 1 < len(ticks):
            if input("[Enter] next change, q quit: ").strip().lower().startswith("q"):
                break
    return 0


def register(sub) -> None:
    p = sub.add_parser("tree", help="draw the task tree (no robot needed) or replay a recorded run's ticks")
    tsub = p.add_subparsers(dest="tree_command", required=True, metavar="ACTION")
    r = tsub.add_parser("render", help="the task tree's structure as a picture or text")
    r.add_argument("--format", choices=FORMATS, default="svg", help="output format (default svg)")
    r.add_argument("--out", metavar="PATH", help="output file (default tree.FORMAT; ascii/dot print to stdout)")
    r.set_defaults(handler=_render)
    rp = tsub.add_parser("replay", help="a recorded run's statuses at a tick, from RUN_DIR/ticks.jsonl")
    rp.add_argument("run_dir", metavar="RUN_DIR", help="run folder (or its ticks.jsonl)")
    rp.add_argument("--tick", type=int, default=None, help="tick to show (default: the last one)")
    rp.add_argument("--format", choices=("svg", "png", "dot", "ascii"), default="svg",
                    help="picture format next to the text (ascii = text only; default svg)")
    rp.add_argument("--out", metavar="PATH", help="picture path (default RUN_DIR/replay_tick_N.FORMAT)")
    rp.add_argument("--changes", action="store_true", help="list every status change with its tick and time")
    rp.add_argument("--step", action="store_true", help="step through the ticks where a status changed")
    rp.set_defaults(handler=_replay)
