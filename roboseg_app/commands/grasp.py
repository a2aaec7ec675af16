"""``roboseg grasp``: propose grasps on a mapper output, index them by part, select one for a task or part list.

Writes into ``--out`` (default: the map folder): ``grasps.json`` (one entry per candidate, best first),
``grasp_stats.json`` and ``grasps.png`` (the cloud with the top candidates as gripper glyphs, the selected one
red). Exit code 0 when a grasp was selected, 1 when none could be (the reason is printed and in the stats).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

log = logging.getLogger("roboseg.grasp")

GRASPS_FILE = "grasps.json"
STATS_FILE = "grasp_stats.json"
PICTURE_FILE = "grasps.png"


def _parse_parts(text: str) -> list[str]:
    from roboseg.errors import ConfigError

    parts = [" ".join(p.split()) for p in text.split(",")]
    parts = [p for p in dict.fromkeys(parts) if p]
    if not parts:
        raise ConfigError(f"--parts {text!r} names no part; give comma-separated part names, e.g. "
                          "--parts \"mug handle\"")
    return parts


def _ik_feasibility(cfg):
    """feasible(grasp): the TCP pose has an IK solution (no collision check: that needs the motion planner)."""
    from roboseg.robot.model import RobotModel

    model = RobotModel(cfg.robot)
    tcp_back = cfg.grasp.gripper.tcp_behind_fingertips_m

    def feasible(g):
        res = model.ik(g.tcp_pose(tcp_back), RobotModel.TCP, q_current=cfg.robot.home_q)
        return True, f"IK ok ({res.position_error_m * 1e3:.2f} mm)"

    return feasible


def _run(args) -> int:
    import numpy as np

    from roboseg.grasping import GraspFailure, make_proposer, plan_grasp
    from roboseg.grasping.render import draw_grasps
    from roboseg.mapping.io import load_map
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    if args.seed is not None:
        cfg.grasp.seed = args.seed
    m = load_map(args.map)
    out = Path(args.out or args.map)
    out.mkdir(parents=True, exist_ok=True)
    part_of_instance = {int(i): info.part for i, info in m.instances.items()}
    resolution = None
    if args.parts is not None:
        targets = _parse_parts(args.parts)
    else:
        from roboseg.errors import ResolutionError
        from roboseg.perception.resolver import make_resolver

        try:
            res = make_resolver(cfg.perception).resolve(args.task, m.part_names())
            targets = list(res.parts)
            resolution = {"task": args.task, **res.to_dict()}
        except ResolutionError as exc:  # e.g. an empty instance table: report it as a selection failure
            targets, resolution = [], {"task": args.task, "parts": [], "reason": str(exc), "resolver": None}
        log.info("task %r -> parts %s (%s)", args.task, targets, resolution["reason"])
    proposer = make_proposer(args.proposer, cfg.grasp)
    feasible = _ik_feasibility(cfg) if args.check_ik else None
    plan = plan_grasp(m.points, m.instance_ids, part_of_instance, targets, colours=m.colours, cfg=cfg.grasp,
                      proposer=proposer, feasible=feasible, rng=np.random.default_rng(cfg.grasp.seed))
    if resolution is not None and not targets and plan.selection.reason is GraspFailure.UNKNOWN_TARGET_PART:
        plan.selection.message = f"the task resolves to no part of the map: {resolution['reason']}"
    sel = plan.selection.index
    entries = []
    for i, g in enumerate(plan.candidates):
        d = g.to_dict()
        entries.append({"T_base_grasp": d["T_base_grasp"], "width_m": d["width_m"], "depth_m": d["depth_m"],
                        "height_m": d["height_m"], "score": d["score"], "part": d["part"],
                        "instance_id": d["instance_id"], "part_share": d["part_share"], "source": d["source"],
                        "selected": i == sel})
    (out / GRASPS_FILE).write_text(json.dumps(entries, indent=1))
    stats = dict(plan.stats)
    stats.update(selected_index=sel, reason=plan.selection.message, resolution=resolution,
                 feasibility="ik" if args.check_ik else "not checked",
                 tried=[{"index": i, "reason": r} for i, r in plan.selection.tried],
                 frame_convention="T_base_grasp: x approach, y closing, z finger height, origin between the "
                                  "fingertips; closing region x in [-depth_m, 0], |y| <= width_m/2, |z| <= height_m/2")
    (out / STATS_FILE).write_text(json.dumps(stats, indent=1))
    if cfg.grasp.picture_top_k > 0:
        title = (f"{len(plan.candidates)} candidates, coverage {stats['coverage']:.2f}; "
                 f"selected: {stats['selected_part'] or plan.selection.reason.value}")
        draw_grasps(out / PICTURE_FILE, m.points, plan.candidates, colours=m.colours, selected=sel,
                    top_k=cfg.grasp.picture_top_k, gripper=cfg.grasp.gripper, title=title)
    summary = {k: stats[k] for k in ("n_candidates", "coverage", "target_parts", "target_candidates",
                                      "selected_part", "top1_part", "failure")}
    summary["out"] = str(out)
    print(json.dumps(summary, indent=2))
    if not plan.ok:
        log.error("no grasp selected (%s): %s", plan.selection.reason.value, plan.selection.message)
        return 1
    return 0


def register(sub) -> None:
    p = sub.add_parser("grasp", help="propose grasps on a map, index them by part, select one for a task")
    p.add_argument("--map", required=True, metavar="DIR", help="mapper output folder (cloud.ply + instances.json)")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--task", metavar="TEXT", help='task sentence, resolved to parts, e.g. "pour with the can"')
    target.add_argument("--parts", metavar="LIST", help='comma-separated target part names, e.g. "mug handle"')
    p.add_argument("--proposer", choices=["antipodal", "anygrasp"], default=None,
                   help="grasp proposer (default: grasp.proposer from the config, antipodal)")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default: the map folder)")
    p.add_argument("--seed", type=int, default=None, help="proposer seed (default: grasp.seed)")
    p.add_argument("--check-ik", action="store_true",
                   help="select only candidates whose TCP pose has a UR5 IK solution (no collision check)")
    p.set_defaults(handler=_run)
