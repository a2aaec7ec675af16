"""``roboseg sim objects|snapshot|...``: the MuJoCo digital twin from the command line.

Each action is a sub-command of ``sim`` registered in :func:`register` through ``ACTIONS``; add new ones
(e.g. ``scan``) there with their own ``add_<action>`` function.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from roboseg.errors import ConfigError

log = logging.getLogger(__name__)


# --- shared helpers (other sim actions reuse them) ----------------------------------------------------------
def add_object_arguments(p, *, required_seed: bool = False) -> None:
    """``--object NAME``, ``--object-file PATH`` and ``--seed S``."""
    p.add_argument("--object", metavar="NAME", help="library object (see `roboseg sim objects`); with --object-file, "
                                                    "the name given to the loaded object")
    p.add_argument("--object-file", metavar="PATH", help="a GLB/GLTF/OBJ whose named sub-meshes (or materials) are "
                                                         "the parts, instead of a library object")
    p.add_argument("--seed", type=int, default=None, required=required_seed,
                   help="seed of the placement and every noise model (default: the config's seed)")


def resolve_object(args):
    """The ObjectSpec named by ``--object`` / ``--object-file``."""
    from roboseg.objects import load_object

    if args.object_file:
        path = Path(args.object_file)
        if not path.exists():
            raise ConfigError(f"--object-file {path}: no such file")
        from roboseg.objects.mesh_loader import load_object_file

        return load_object_file(path, **({"name": args.object} if args.object else {}))
    if not args.object:
        raise ConfigError("give --object NAME (see `roboseg sim objects`) or --object-file PATH")
    return load_object(name=args.object)


def resolve_seed(args, cfg) -> int:
    return cfg.seed if args.seed is None else int(args.seed)


# --- sim objects ----------------------------------------------------------------------------------------------
def _objects(args) -> int:
    from roboseg.objects import bounds, get_object, list_objects

    rows = []
    for name in list_objects():
        spec = get_object(name)
        b = bounds(spec)
        rows.append({"name": name, "description": spec.description, "mass_kg": round(spec.mass_kg, 4),
                     "size_m": [round(float(v), 4) for v in (b[1] - b[0])],
                     "parts": [{"index": i, "name": p.name, "mass_kg": p.mass_kg, "friction": p.friction,
                                "graspable": p.graspable, "pieces": len(p.pieces)} for i, p in enumerate(spec.parts)]})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    header = f"{'object':<18} {'size x/y/z (mm)':<18} {'mass':>7}  parts (index: name [mass kg, friction])"
    print(header)
    print("-" * len(header))
    for r in rows:
        size = "/".join(f"{v * 1e3:.0f}" for v in r["size_m"])
        parts = "; ".join(f"{p['index']}: {p['name']} [{p['mass_kg']:.3f}, {p['friction']:.2f}]"
                          + ("" if p["graspable"] else " (not graspable)") for p in r["parts"])
        print(f"{r['name']:<18} {size:<18} {r['mass_kg']:>5.3f}kg  {parts}")
    print(f"\n{len(rows)} objects; bring your own with --object-file PATH (GLB/GLTF/OBJ, named sub-meshes = parts)")
    return 0


def add_objects(sub) -> None:
    p = sub.add_parser("objects", help="list the object library and each object's parts")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=_objects)


# --- sim snapshot ---------------------------------------------------------------------------------------------
def _snapshot(args) -> int:
    from roboseg.sim.snapshot import take_snapshot, write_snapshot
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    seed = resolve_seed(args, cfg)
    spec = resolve_object(args)
    snap = take_snapshot(spec, seed=seed, sim=cfg.sim, robot=cfg.robot, camera=cfg.camera)
    paths = write_snapshot(args.out, snap)
    labels = snap.frame.labels
    seen = [i for i in range(len(spec.parts)) if labels is not None and (labels == i).any()]
    print(f"snapshot of {spec.name} (seed {seed}): {len(seen)}/{len(spec.parts)} parts in view, "
          f"{snap.frame.valid_depth_fraction:.0%} valid depth -> {Path(args.out)}")
    for role, path in paths.items():
        print(f"  {role:<11} {path}")
    return 0


def add_snapshot(sub) -> None:
    p = sub.add_parser("snapshot", help="one simulated wrist-camera view of an object with its ground truth")
    add_object_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.set_defaults(handler=_snapshot)


# --- sim scan -------------------------------------------------------------------------------------------------
CONTACT_SHEET_FRAMES = 8


def _scan(args) -> int:
    import numpy as np

    from roboseg.scan.recording import RecordedCamera
    from roboseg.sim.scan import run_sim_scan
    from roboseg_app.config import config_from_args
    from roboseg_app.viz.contact_sheet import pick_evenly, write_contact_sheet

    extra = {"scan": {"n_views": args.views}} if args.views is not None else None
    cfg = config_from_args(args, extra)
    seed = resolve_seed(args, cfg)
    spec = resolve_object(args)
    out = Path(args.out)
    seen: set[int] = set()

    def note_parts(frame) -> None:  # counted as frames stream in, so the recording is not read back for it
        if frame.labels is not None:
            seen.update(np.unique(frame.labels[frame.labels >= 0]).tolist())

    res = run_sim_scan(spec, seed=seed, sim=cfg.sim, robot=cfg.robot, camera=cfg.camera, scan=cfg.scan,
                       record_to=out, on_frame=note_parts)
    cam = RecordedCamera(out)
    picked = [cam.load(i) for i in pick_evenly(len(cam), CONTACT_SHEET_FRAMES)]
    sheet = write_contact_sheet(out / "contact_sheet.png", picked, spec.part_names,
                                f"{spec.name}, seed {seed}: {res.stats.frames} frames, {len(res.plan.views)} views "
                                f"(SIMULATED: MuJoCo twin, ground-truth labels)")
    missing = [spec.parts[i].name for i in range(len(spec.parts)) if i not in seen]
    print(f"scan of {spec.name} (seed {seed}): {res.stats.frames} frames at {cfg.scan.fps:g} Hz over "
          f"{res.stats.duration_s:.1f} s simulated ({res.stats.wall_time_s:.1f} s wall), "
          f"{len(res.plan.views)} views -> {out}")
    print(f"  parts seen: {len(seen)}/{len(spec.parts)}" + (f" (never seen: {', '.join(missing)})" if missing else ""))
    print(f"  contact sheet: {sheet}")
    return 0


def add_scan(sub) -> None:
    p = sub.add_parser("scan", help="record a simulated scan (frames, poses, ground truth) and a contact sheet")
    add_object_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="recording folder (created)")
    p.add_argument("--views", type=int, default=None, metavar="N", help="number of viewpoints (default: scan.n_views)")
    p.set_defaults(handler=_scan)


# Sub-commands of `roboseg sim`, in help order: name -> function adding its parser to the sub-parsers.
ACTIONS = {"objects": add_objects, "snapshot": add_snapshot, "scan": add_scan}


def register(sub) -> None:
    p = sub.add_parser("sim", help="the MuJoCo digital twin: object library, snapshots, simulated scans")
    ssub = p.add_subparsers(dest="sim_command", required=True, metavar="ACTION")
    for add in ACTIONS.values():
        add(ssub)
