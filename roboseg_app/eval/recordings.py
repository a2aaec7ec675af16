"""Scans of the evaluation: recorded once per (object, seed) in the twin, then replayed for every mapper variant.

With ``reuse``, a recording folder (``roboseg.scan.recording``) whose ``eval_scan.json`` names the same scan settings
(the config sections that change what the camera sees) is replayed instead of scanned again, so a second
``roboseg eval --reuse-scans`` skips the expensive part (the report says how many scans were reused).

Two derived views of a recording, both documented in the report:

- :func:`rescale_frames`: the frames at a lower image resolution (colour area-averaged, depth and labels nearest,
  intrinsics scaled) for the runtime growth curves.
- :func:`rederive_kinematic`: the kinematic camera poses a robot with a *different* hand-eye calibration error
  would have reported for the same motion: FK(measured joints) x true mount x error. The images do not depend on
  the hand-eye error (the simulated camera sits at the true mount), so this is exactly the scan that robot would
  have produced, except that its scan viewpoints were planned with the recorded robot's calibration (a few mm).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import shutil
from pathlib import Path

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.geometry.transforms import Transform

log = logging.getLogger(__name__)

SCAN_KEY_FILE = "eval_scan.json"
# Config sections that decide what a simulated scan records.
SCAN_SECTIONS = ("sim", "camera", "scan", "robot")


def recording_name(obj: str, seed: int) -> str:
    return f"{obj}_s{seed}"


def scan_key(cfg, obj: str, seed: int) -> dict:
    """What a recording depends on: object, seed and the scan-relevant config sections (digest + values)."""
    sections = {k: getattr(cfg, k).model_dump(mode="json") for k in SCAN_SECTIONS}
    blob = json.dumps({"object": obj, "seed": seed, **sections}, sort_keys=True)
    return {"object": obj, "seed": seed, "digest": hashlib.sha256(blob.encode()).hexdigest()[:16]}


def ensure_recording(root: str | Path, obj: str, seed: int, cfg, *, reuse: bool = False) -> tuple[Path, dict]:
    """The recording of ``obj`` at ``seed`` under ``root``: scanned now, unless ``reuse`` and an identical one exists.

    Returns (folder, info) with info: ``reused`` (bool), ``scan_wall_s`` (s, 0 when reused), ``frames``.
    """
    from roboseg.objects import load_object
    from roboseg.sim.scan import run_sim_scan

    path = Path(root) / recording_name(obj, seed)
    key = scan_key(cfg, obj, seed)
    key_file = path / SCAN_KEY_FILE
    if reuse and key_file.exists() and (path / "meta.json").exists():
        try:
            old = json.loads(key_file.read_text())
        except json.JSONDecodeError:
            old = {}
        if old.get("digest") == key["digest"]:
            meta = json.loads((path / "meta.json").read_text())
            log.info("reusing the recorded scan %s (%d frames)", path, meta.get("n_frames", 0))
            return path, {"reused": True, "scan_wall_s": 0.0, "frames": int(meta.get("n_frames", 0)),
                          "completed": bool(meta.get("frames_completed", True))}
    if path.exists():
        shutil.rmtree(path)
    res = run_sim_scan(load_object(name=obj), seed=seed, sim=cfg.sim, robot=cfg.robot, camera=cfg.camera,
                       scan=cfg.scan, record_to=path)
    key_file.write_text(json.dumps({**key, "scan_wall_s": res.stats.wall_time_s}, indent=2))
    return path, {"reused": False, "scan_wall_s": res.stats.wall_time_s, "frames": res.stats.frames,
                  "completed": res.stats.completed}


def read_meta(path: str | Path) -> dict:
    from roboseg.scan.recording import read_recording_meta

    return read_recording_meta(path)


def load_frames(path: str | Path, max_frames: int | None = None) -> tuple[dict, list[RGBDFrame]]:
    """Meta and frames of a recording (all decoded into memory: every variant replays the same arrays)."""
    from roboseg.scan.recording import RecordedCamera

    cam = RecordedCamera(path)
    n = len(cam) if max_frames is None else min(len(cam), int(max_frames))
    return cam.meta, [cam.load(i) for i in range(n)]


def rescale_frames(frames: list[RGBDFrame], scale: float) -> list[RGBDFrame]:
    """The frames at ``scale`` x their resolution (colour INTER_AREA, depth and labels nearest)."""
    import cv2

    if scale == 1.0:
        return list(frames)
    out = []
    for f in frames:
        intr = f.intrinsics.scaled(scale)
        size = (intr.width, intr.height)
        colour = cv2.resize(f.colour, size, interpolation=cv2.INTER_AREA)
        depth = cv2.resize(f.depth, size, interpolation=cv2.INTER_NEAREST)
        labels = None if f.labels is None else cv2.resize(f.labels.astype(np.int32), size,
                                                          interpolation=cv2.INTER_NEAREST)
        out.append(dataclasses.replace(f, colour=colour, depth=depth, labels=labels, intrinsics=intr,
                                       meta={**f.meta, "rescaled": scale}))
    return out


def hand_eye_error_transform(seed: int, translation_mm: float, rotation_deg: float) -> Transform:
    """The twin's hand-eye error of ``seed`` (its direction) with the given magnitudes (``T_cam_camb``)."""
    from roboseg.sim.config import PoseErrorConfig
    from roboseg.sim.noise import PoseErrorModel

    cfg = PoseErrorConfig(enabled=True, hand_eye_translation_mm=translation_mm, hand_eye_rotation_deg=rotation_deg)
    return PoseErrorModel(cfg, seed).T_cam_camb


def rederive_kinematic(frames: list[RGBDFrame], robot_cfg, seed: int, translation_mm: float, rotation_deg: float,
                       recorded_error: tuple[float, float]) -> tuple[list[RGBDFrame], dict]:
    """Frames whose kinematic pose is FK(measured q) x true mount x (error of ``seed`` at the given magnitudes).

    recorded_error: (translation mm, rotation deg) the recording was made with; the same formula with it must
    reproduce the recorded poses, which is checked and returned (``check_*``: largest deviation, m and rad).
    """
    from roboseg.robot.model import RobotModel

    model = RobotModel(robot_cfg)
    T_flange_cam = robot_cfg.hand_eye.transform(model.FLANGE, model.CAMERA)
    E_new = hand_eye_error_transform(seed, translation_mm, rotation_deg)
    E_rec = hand_eye_error_transform(seed, *recorded_error)
    mount_new = Transform(T_flange_cam.matrix @ E_new.matrix, model.FLANGE, model.CAMERA)
    mount_rec = Transform(T_flange_cam.matrix @ E_rec.matrix, model.FLANGE, model.CAMERA)
    out, dev_t, dev_r = [], 0.0, 0.0
    for f in frames:
        T_flange = model.fk(f.joint_positions, model.FLANGE)
        dt, dr = (T_flange @ mount_rec).renamed("base", "cam").distance(f.T_base_cam)
        dev_t, dev_r = max(dev_t, dt), max(dev_r, dr)
        out.append(dataclasses.replace(f, T_base_cam=(T_flange @ mount_new).renamed("base", "cam")))
    info = {"translation_mm": translation_mm, "rotation_deg": rotation_deg,
            "check_max_translation_m": dev_t, "check_max_rotation_rad": dev_r}
    if dev_t > 1e-6 or dev_r > 1e-6:
        log.warning("re-derived kinematic poses do not reproduce the recording (%.2g m, %.2g rad): the recording "
                    "was not made with this robot config / pose-error setting", dev_t, dev_r)
    return out, info


def pose_errors(poses: list[tuple[int, Transform]], frames: list[RGBDFrame]) -> dict:
    """Mean / max translation (mm) and rotation (deg) error of estimated camera poses against the true ones."""
    truth = {f.index: f.T_base_cam_true for f in frames if f.T_base_cam_true is not None}
    dt, dr = [], []
    for idx, T in poses:
        T_true = truth.get(idx)
        if T_true is None:
            continue
        t, r = T.distance(T_true.renamed("base", "cam"))
        dt.append(t)
        dr.append(r)
    if not dt:
        return {"n": 0}
    dt, dr = np.asarray(dt) * 1e3, np.degrees(np.asarray(dr))
    return {"n": len(dt), "mean_translation_mm": float(dt.mean()), "max_translation_mm": float(dt.max()),
            "mean_rotation_deg": float(dr.mean()), "max_rotation_deg": float(dr.max())}
