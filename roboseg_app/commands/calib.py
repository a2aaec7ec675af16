"""``roboseg calib check``: is the hand-eye calibration consistent? Exit 0 "ok", 1 "hand-eye error suspected".

In the twin (profile ``sim``, the default) a library object is placed from the seed and the views are taken with
the simulated camera, optionally with a deliberate hand-eye error (``--hand-eye-error-mm X``: a pure translation
error of X mm in a seeded random direction, replacing ``sim.pose_error``'s hand-eye error). On the real cell
(``--set profile=real`` or the real profile) the arm scans whatever stands in the object region.
"""

from __future__ import annotations

import json
import logging

import numpy as np

from roboseg.errors import ConfigError

log = logging.getLogger(__name__)

EXIT_OK, EXIT_SUSPECTED = 0, 1
DEFAULT_OBJECT = "mug"  # enough vertical surface in every direction for the views to lock onto


def _target_sim(args, cfg):
    from roboseg.objects.placement import random_placement
    from roboseg_app.commands.sim import resolve_object, resolve_seed

    if not args.object and not args.object_file:
        args.object = DEFAULT_OBJECT
        log.info("no --object given: checking with the %s", DEFAULT_OBJECT)
    obj = resolve_object(args)
    seed = resolve_seed(args, cfg)
    return obj, seed, random_placement(obj, seed)


def _check_sim(args, cfg, check_cfg):
    from roboseg.calib.handeye_check import run_check
    from roboseg.robot.model import RobotModel
    from roboseg.sim.devices import make_sim_devices
    from roboseg.sim.twin import DigitalTwin

    obj, seed, T_obj = _target_sim(args, cfg)
    pose_error = cfg.sim.pose_error
    if args.hand_eye_error_mm is not None:
        if args.hand_eye_error_mm < 0:
            raise ConfigError(f"--hand-eye-error-mm must be >= 0, got {args.hand_eye_error_mm}")
        pose_error = pose_error.model_copy(update={"enabled": True, "hand_eye_translation_mm": args.hand_eye_error_mm,
                                                   "hand_eye_rotation_deg": 0.0})
    twin = DigitalTwin(cfg.sim, cfg.robot, obj, T_obj, camera=cfg.camera)
    devices = make_sim_devices(twin, seed=seed, pose_error=pose_error, camera=cfg.camera)
    target = T_obj.translation + np.array([0.0, 0.0, check_cfg.target_height_m])
    with devices:
        result = run_check(devices.arm, devices.camera, RobotModel(cfg.robot), target, check_cfg)
    t_err, r_err = devices.pose_error.hand_eye_error
    result.meta.update({"backend": "sim (MuJoCo digital twin)", "object": obj.name, "seed": seed,
                        "simulated_hand_eye_error_mm": round(t_err * 1e3, 3),
                        "simulated_hand_eye_error_deg": round(float(np.degrees(r_err)), 3)})
    return result


def _check_real(args, cfg, check_cfg):
    from roboseg.calib.handeye_check import run_check
    from roboseg.cell import OBJECT_REGION_CENTRE_XY_M, TABLE_TOP_Z_M
    from roboseg.hardware.realsense import JointStateBuffer, JointStatePoller, RealSenseCamera
    from roboseg.hardware.ur_rtde_arm import URRtdeArm
    from roboseg.motion.safety import InterruptGuard, SafeArm, SafetyLimits
    from roboseg.robot.model import RobotModel

    if args.hand_eye_error_mm is not None:
        raise ConfigError("--hand-eye-error-mm injects an error in the twin only; drop it on the real cell")
    hw = cfg.hardware
    model = RobotModel(cfg.robot)
    limits = SafetyLimits(cfg.motion.safety, model)
    ur = URRtdeArm(hw.ur_host, safety=limits, frequency_hz=hw.rtde_frequency_hz, lookahead_time_s=hw.servo_lookahead_s,
                   gain=hw.servo_gain)
    arm = SafeArm(ur, limits)
    buffer = JointStateBuffer()
    camera = RealSenseCamera(serial=hw.camera_serial, joint_source=buffer, robot_model=model,
                             fps=int(cfg.camera.fps))
    target = np.array([*OBJECT_REGION_CENTRE_XY_M, TABLE_TOP_Z_M + check_cfg.target_height_m])
    with arm, camera, InterruptGuard(ur):
        poller = JointStatePoller(ur, buffer, hw.joint_poll_hz)
        poller.start()
        try:
            result = run_check(arm, camera, model, target, check_cfg)
        finally:
            poller.stop()
    result.meta.update({"backend": "real (ur_rtde + RealSense)", "ur_host": hw.ur_host})
    return result


def _check(args) -> int:
    from roboseg.calib.handeye_check import HandEyeCheckConfig
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    check_cfg = HandEyeCheckConfig()
    if args.threshold_mm is not None:
        check_cfg = check_cfg.model_copy(update={"threshold_mm": float(args.threshold_mm)})
    if args.positions is not None:
        check_cfg = HandEyeCheckConfig.model_validate({**check_cfg.model_dump(), "positions": args.positions})
    result = _check_real(args, cfg, check_cfg) if cfg.profile == "real" else _check_sim(args, cfg, check_cfg)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.message())
        if "simulated_hand_eye_error_mm" in result.meta:
            print(f"(simulated: {result.meta['object']}, seed {result.meta['seed']}, hand-eye error "
                  f"{result.meta['simulated_hand_eye_error_mm']} mm / {result.meta['simulated_hand_eye_error_deg']} deg)")
    return EXIT_OK if result.ok else EXIT_SUSPECTED


def register(sub) -> None:
    from roboseg_app.commands.sim import add_object_arguments

    p = sub.add_parser("calib", help="calibration self-checks")
    csub = p.add_subparsers(dest="calib_command", required=True, metavar="ACTION")
    c = csub.add_parser("check", help="hand-eye self-check: do views from different flange poses agree? "
                                      "(exit 0 ok, 1 error suspected)")
    add_object_arguments(c)
    c.add_argument("--hand-eye-error-mm", type=float, default=None, metavar="X",
                   help="twin only: inject a hand-eye translation error of X mm (replaces sim.pose_error's)")
    c.add_argument("--threshold-mm", type=float, default=None, metavar="T",
                   help="largest allowed offset between roll-flipped views (default 4 mm)")
    c.add_argument("--positions", type=int, default=None, metavar="N",
                   help="view positions, each taken at two camera rolls (default 4)")
    c.add_argument("--json", action="store_true", help="machine-readable result")
    c.set_defaults(handler=_check)
