"""``roboseg run``: one unattended task run, end to end, into a run folder.

The behaviour tree (``trees.builder``) sequences preflight -> part discovery -> scan with the mapper -> export ->
coverage (rescans) -> task resolution -> grasp proposals -> plan / execute / verify per candidate -> report.
The run folder gets ``result.json``, ``config.yaml``, ``log.txt``, ``ticks.jsonl``, ``tree.svg`` (the structure),
``tree_final.svg`` (the last tick's statuses), ``map/`` (the mapper's export), ``grasps.json`` / ``grasp_stats.json``
/ ``grasps.png``, ``first_frame.png``, ``keyframes/`` and ``report.html``.

Exit code 0 on success, 1 when the task failed (the reason is in ``result.json``), 130 when interrupted.
"""

from __future__ import annotations

import logging
import time
import traceback
from pathlib import Path

from roboseg.errors import ConfigError

log = logging.getLogger("roboseg.run")

LOG_FILE = "log.txt"
CONFIG_FILE = "config.yaml"
TICKS_FILE = "ticks.jsonl"
TREE_FILE = "tree.svg"
TREE_FINAL_FILE = "tree_final.svg"
TREE_LIVE_FILE = "tree_live.svg"
# The arm counts as at rest (stopped) when no joint moves faster than this [rad/s].
ARM_REST_SPEED_RAD_S = 0.01
LOG_FORMAT = "%(asctime)s.%(msecs)03d %(levelname)-7s %(threadName)s %(name)s: %(message)s"


def load_spec(object_name: str | None, object_file: str | None, *, required: bool):
    """The object description: a library object, a mesh file, or None (real cell, a name the library lacks)."""
    from roboseg.errors import UnknownObjectError
    from roboseg.objects import list_objects, load_object

    if object_file:
        return load_object(path=object_file, object_name=object_name)
    if object_name is None:
        raise ConfigError("name the object: --object NAME (see `roboseg sim objects`) or --object-file PATH")
    if object_name in list_objects() or required:
        try:
            return load_object(name=object_name)
        except UnknownObjectError:
            raise
    log.info("object %r is not in the library: running without its description", object_name)
    return None


class _FileLog:
    """Python logging of the whole run into ``log.txt`` (DEBUG for roboseg, INFO for the rest)."""

    def __init__(self, path: Path, quiet_console: bool):
        self.handler = logging.FileHandler(path, mode="a", encoding="utf-8")
        self.handler.setLevel(logging.DEBUG)
        self.handler.setFormatter(logging.Formatter(LOG_FORMAT, datefmt="%H:%M:%S"))
        self.root = logging.getLogger()
        self._old_root_level = self.root.level
        self._console: list[tuple[logging.Handler, int]] = []
        self.root.addHandler(self.handler)
        if self.root.level > logging.INFO or self.root.level == logging.NOTSET:
            self.root.setLevel(logging.INFO)
        if quiet_console:  # the progress lines replace INFO logging on the terminal
            for h in self.root.handlers:
                if h is not self.handler and isinstance(h, logging.StreamHandler) and h.level < logging.WARNING:
                    self._console.append((h, h.level))
                    h.setLevel(logging.WARNING)

    def close(self) -> None:
        for h, lvl in self._console:
            h.setLevel(lvl)
        self.root.removeHandler(self.handler)
        self.root.setLevel(self._old_root_level)
        self.handler.close()


def execute_run(cfg, request, out_dir: str | Path, *, backend_overrides: dict | None = None,
                cell_options: dict | None = None, cell=None, progress_stream=None, show_tree: bool = False,
                quiet_console: bool = True) -> dict:
    """Run one task and write its run folder. Returns the result (``result.json``'s content).

    backend_overrides: keyword arguments of :func:`roboseg.runtime.backends.make_backends` (inject a discoverer,
    proposer, segmenter factory or planning factory); cell_options: of the simulated cell (e.g. a gripper
    wrapper); cell: an already built cell (trials reuse the twin). Raises only for bad input and bugs; world
    failures end up in the result.
    """
    import py_trees

    from roboseg.runtime.backends import make_backends
    from roboseg.runtime.cell import make_cell
    from roboseg.runtime.context import RunContext
    from roboseg.runtime.results import RESULT_FILE
    from roboseg_app.config import dump_config
    from trees import keys
    from trees.builder import build_task_tree
    from trees.render import TickLog, render
    from trees.runner import LiveTreePicture, Progress, TreeRunner

    out = Path(out_dir)
    if (out / RESULT_FILE).exists():
        raise ConfigError(f"{out} already holds a run ({RESULT_FILE}); choose another --out or remove it")
    out.mkdir(parents=True, exist_ok=True)
    flog = _FileLog(out / LOG_FILE, quiet_console)
    ctx = None
    tick_log = None
    status = "failure"
    error_text = None
    runner = None
    try:
        dump_config(cfg, out / CONFIG_FILE)
        log.info("run: object %s, task %r, seed %d, profile %s -> %s", request.object_name, request.task,
                 request.seed, cfg.profile, out)
        spec = load_spec(request.object_name, request.object_file, required=cfg.profile == "sim")
        if cell is None:
            cell = make_cell(cfg, spec, request.seed, **(cell_options or {}))
        backends = make_backends(cfg, spec, request.seed, **(backend_overrides or {}))
        py_trees.blackboard.Blackboard.clear()
        ctx = RunContext(cfg=cfg, request=request, cell=cell, backends=backends, run_dir=out)
        root = build_task_tree(cfg, ctx)
        writer = py_trees.blackboard.Client(name="run command")
        writer.register_key(key=keys.REQUEST, access=py_trees.common.Access.WRITE)
        writer.set(keys.REQUEST, request)
        try:
            render(_structure(root), out / TREE_FILE, "svg", title=f"RoboSeg task tree: {request.task}")
            ctx.add_artefact("tree", out / TREE_FILE)
        except Exception as exc:  # noqa: BLE001 - graphviz missing must not stop a run
            log.warning("could not draw %s: %s", TREE_FILE, exc)
        tick_log = TickLog(out / TICKS_FILE, root) if cfg.run.record_ticks else None
        progress = Progress(root, progress_stream, show_tree=show_tree) if progress_stream is not False else None
        live = LiveTreePicture(root, out / TREE_LIVE_FILE) if cfg.run.live_tree_picture else None
        runner = TreeRunner(root, ctx, period_s=cfg.run.tick_period_s, tick_log=tick_log, progress=progress,
                            live=live)
        runner.setup()
        final = runner.run()
        status = "interrupted" if ctx.stop_flag.is_set() else ("success" if final.value == "SUCCESS" else "failure")
    except KeyboardInterrupt:
        status = "interrupted"
        if ctx is not None:
            ctx.stop_flag.set("operator interrupt (Ctrl-C)")
            ctx.stop_arm()
        log.warning("interrupted")
    except BaseException as exc:
        from roboseg.errors import RoboSegError

        if isinstance(exc, RoboSegError) and ctx is None:
            raise  # bad input before anything ran: the command prints it
        if isinstance(exc, RoboSegError):  # a world failure outside the tick (connecting the cell)
            status = "failure"
            where = "preflight (connecting the cell)" if runner is not None and runner.ticks == 0 else "run"
            error_text = f"{where}: {exc}"
            log.error("run failed: %s", error_text)
            log.debug("%s", traceback.format_exc())
        else:
            status = "crashed"
            error_text = f"{type(exc).__name__}: {exc}"
            log.error("run crashed: %s\n%s", error_text, traceback.format_exc())
        if status == "crashed":
            _finalise(ctx, out, tick_log, runner, status, error_text)
            flog.close()
            raise
    result = _finalise(ctx, out, tick_log, runner, status, error_text)
    flog.close()
    return result


def _structure(root):
    from trees.render import structure

    return structure(root)


def _finalise(ctx, out: Path, tick_log, runner, status: str, error_text: str | None) -> dict:
    """Make the run folder complete whatever happened: arm at rest, mapper stopped, result, pictures, report."""
    from roboseg.runtime.results import RESULT_FILE, assemble_result, write_json_atomic
    from trees import keys
    from trees.render import render, statuses, structure

    if ctx is None:
        return {"status": status, "success": False, "failure_reason": error_text}
    interrupted = ctx.stop_flag.is_set() or status == "interrupted"
    if interrupted and ctx.cell.simulated:
        try:  # let the stopped arm come to rest before the folder is closed (the twin steps its physics)
            ctx.call("settle", lambda: ctx.cell.hold(ctx.cfg.run.settle_after_stop_s), timeout=30.0)
        except Exception:  # noqa: BLE001
            log.exception("could not let the arm settle")
    if ctx.mapper is not None and not ctx.mapper_stopped:
        try:
            ctx.mapper.stop()
            ctx.mapper_stopped = True
        except Exception:  # noqa: BLE001
            log.exception("stopping the mapper failed")
    import py_trees

    storage = py_trees.blackboard.Blackboard.storage
    data = {k.lstrip("/"): storage.get(k) for k in keys.ALL}
    result = data.get("result")
    if result is None or interrupted or status == "crashed" or error_text:
        reason = error_text
        if interrupted:
            reason = f"interrupted ({ctx.stop_flag.reason or 'Ctrl-C'}) during {ctx.interrupted_during or 'the run'}"
        result = assemble_result(ctx, data, status="interrupted" if interrupted else
                                 (status if status != "success" else None), failure_reason=reason)
    result["ticks"] = runner.ticks if runner is not None else 0
    try:
        speed = ctx.call("arm speed", ctx.cell.arm_speed, timeout=10.0) if ctx.cell.connected else None
    except Exception:  # noqa: BLE001
        speed = None
    result["arm_speed_rad_s"] = None if speed is None else round(speed, 5)
    result["arm_at_rest"] = None if speed is None else bool(speed < ARM_REST_SPEED_RAD_S)
    write_json_atomic(out / RESULT_FILE, result)
    if runner is not None and runner.live is not None:
        runner.live.close()
    if tick_log is not None:
        tick_log.end(status=result["status"], success=result["success"], ticks=result["ticks"],
                     failure_reason=result["failure_reason"])
        tick_log.close()
    if runner is not None:
        try:
            render(structure(runner.root), out / TREE_FINAL_FILE, "svg", statuses(runner.root),
                   title=f"{result['status'].upper()}: {result.get('failure_reason') or 'task done'}")
            ctx.add_artefact("tree_final", out / TREE_FINAL_FILE)
        except Exception as exc:  # noqa: BLE001
            log.warning("could not draw %s: %s", TREE_FINAL_FILE, exc)
    try:
        from roboseg_app.report.run_report import write_run_artefacts

        write_run_artefacts(ctx, data, result)
    except Exception:  # noqa: BLE001 - a broken picture must not lose the result
        log.exception("writing the run report failed")
    result["artefacts"] = dict(ctx.artefacts)
    write_json_atomic(out / RESULT_FILE, result)
    try:
        ctx.call("disconnect", ctx.cell.disconnect, timeout=30.0)
    except Exception:  # noqa: BLE001
        log.exception("disconnecting the cell failed")
    ctx.close()
    return result


def _parse_targets(text: str | None) -> list[str] | None:
    if not text:
        return None
    parts = [" ".join(p.split()) for p in text.split(",") if p.strip()]
    return parts or None


def summary_line(result: dict) -> str:
    if result.get("success"):
        g = result.get("selected_grasp") or {}
        return (f"SUCCESS: lifted by {g.get('part')!r} (score {g.get('score')}), physical and part success, "
                f"{result.get('n_attempts', 0)} attempt(s), {result.get('timings_s', {}).get('total', 0):.0f} s")
    return (f"{result.get('status', 'failure').upper()}: physical {result.get('physical_success')}, part "
            f"{result.get('part_success')}: {result.get('failure_reason')}")


def _run(args) -> int:
    from roboseg.runtime.context import RunRequest
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    seed = cfg.seed if args.seed is None else args.seed
    cfg.seed = seed
    if args.reuse_map:
        cfg.run.reuse_map = args.reuse_map
    name = args.object or (Path(args.object_file).stem if args.object_file else None)
    request = RunRequest(task=args.task, object_name=name, seed=seed, object_file=args.object_file,
                         judge_parts=_parse_targets(args.target))
    if not request.task or not request.task.strip():
        raise ConfigError('--task needs a sentence, e.g. --task "lift the mug by its handle"')
    t0 = time.perf_counter()
    result = execute_run(cfg, request, args.out, show_tree=args.show_tree, quiet_console=args.verbose == 0)
    print(summary_line(result))
    print(f"run folder: {args.out} (report: {Path(args.out) / 'report.html'}; {time.perf_counter() - t0:.0f} s)")
    if result.get("status") == "interrupted":
        return 130
    return 0 if result.get("success") else 1


def register(sub) -> None:
    p = sub.add_parser("run", help="one unattended task run end to end (discover, scan, map, grasp, verify)")
    obj = p.add_mutually_exclusive_group(required=True)
    obj.add_argument("--object", metavar="NAME", help="library object (see `roboseg sim objects`)")
    obj.add_argument("--object-file", metavar="PATH", help="your own GLB/GLTF/OBJ (named sub-meshes = parts)")
    p.add_argument("--task", required=True, metavar="TEXT", help='task sentence, e.g. "pour water"')
    p.add_argument("--seed", type=int, default=None, help="seed of the placement, noise and planners "
                                                          "(default: the config's seed)")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder to create")
    p.add_argument("--target", metavar="PARTS", default=None,
                   help="comma-separated library part name(s) that count as the right part for part success "
                        "(default: the parts the task resolves to)")
    p.add_argument("--reuse-map", metavar="DIR", default=None,
                   help="skip the scan: grasp on the map folder of an earlier run of the same object and seed")
    p.add_argument("--show-tree", action="store_true", help="print the whole tree with statuses on every change")
    p.set_defaults(handler=_run)
