"""``roboseg robot fk|ik``: the kinematic model from the command line (handy against a teach pendant)."""

from __future__ import annotations

import json

import numpy as np

from roboseg.errors import ConfigError
from roboseg.geometry.transforms import Transform


def _parse_floats(text: str, n: int, what: str) -> np.ndarray:
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise ConfigError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n:
        raise ConfigError(f"{what} must have {n} values, got {len(vals)} ({text!r})")
    return np.array(vals)


def _fk(args) -> int:
    from roboseg.robot.model import RobotModel
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    model = RobotModel(cfg.robot)
    q = _parse_floats(args.q, 6, "--q (joint angles in rad)")
    T = model.fk(q, args.frame)
    clean = lambda v: [round(float(x), 9) + 0.0 for x in v]  # noqa: E731  (drop 1e-12 round-off and -0.0)
    rows = ",\n    ".join(json.dumps(clean(r)) for r in T.matrix)
    print("{\n" + f'  "frame": "{T.name}",\n  "q_rad": {json.dumps(clean(q))},\n'
          f'  "matrix": [\n    {rows}\n  ],\n  "xyz_m": {json.dumps(clean(T.translation))},\n'
          f'  "rpy_rad": {json.dumps(clean(T.rpy()))}\n' + "}")
    return 0


def _ik(args) -> int:
    from roboseg.robot.model import RobotModel
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    model = RobotModel(cfg.robot)
    xyz = _parse_floats(args.xyz, 3, "--xyz (m)")
    rpy = _parse_floats(args.rpy, 3, "--rpy (rad)")
    q_cur = _parse_floats(args.q_current, 6, "--q-current (rad)") if args.q_current else None
    res = model.ik(Transform.from_xyz_rpy(xyz, rpy, "base", args.frame), args.frame, q_current=q_cur)
    print(json.dumps({"q_rad": res.q.tolist(), "position_error_m": res.position_error_m,
                      "rotation_error_rad": res.rotation_error_rad, "seeds_tried": res.seeds_tried}, indent=2))
    return 0


def register(sub) -> None:
    p = sub.add_parser("robot", help="UR5 kinematics: forward and inverse kinematics")
    rsub = p.add_subparsers(dest="robot_command", required=True, metavar="ACTION")
    fk = rsub.add_parser("fk", help="print T_base_<frame> (4x4, metres) for joint angles")
    fk.add_argument("--q", required=True, help='six joint angles in rad, e.g. "0,-1.57,1.57,-1.57,-1.57,0"')
    fk.add_argument("--frame", default="tool0", help="tool0 (flange, default), tcp or cam")
    fk.set_defaults(handler=_fk)
    ik = rsub.add_parser("ik", help="joint angles (rad) reaching a pose of a frame")
    ik.add_argument("--xyz", required=True, help="target position in the base frame, m: x,y,z")
    ik.add_argument("--rpy", default="3.14159,0,0", help="target roll,pitch,yaw in rad (default: pointing down)")
    ik.add_argument("--frame", default="tcp", help="tcp (default), tool0 or cam")
    ik.add_argument("--q-current", default=None, help="current joint angles (rad); the nearest solution wins")
    ik.set_defaults(handler=_ik)
