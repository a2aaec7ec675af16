"""Scan recordings: a folder of frames that replays through the Camera interface.

Layout of a recording folder::

    meta.json            object, seed, parts, fps, source, T_base_obj, hand-eye (used and true), frame count
    intrinsics.json      CameraIntrinsics
    frames.jsonl         one line per frame: index, timestamp (s), joint_positions (rad, as measured),
                         T_base_cam (kinematic, 4x4), T_base_cam_true (4x4 or null), q_true (rad or null)
    frames/NNNNNN_rgb.png     colour (RGB stored as PNG)
    frames/NNNNNN_depth.png   depth, uint16 in units of DEPTH_PNG_UNIT_M (0 = invalid)
    frames/NNNNNN_labels.png  ground-truth part index + 1 as uint16 (0 = background), simulator only

Depth is stored losslessly at 0.1 mm, well below the sensor's 1 mm quantisation.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import RecordingError
from roboseg.geometry.transforms import Transform
from roboseg.interfaces.camera import Camera

log = logging.getLogger(__name__)

DEPTH_PNG_UNIT_M = 1e-4
MAX_STORABLE_DEPTH_M = 65535 * DEPTH_PNG_UNIT_M
FRAMES_DIR = "frames"
FRAME_INDEX_FILE = "frames.jsonl"


def _cv2():
    import cv2

    return cv2


class ScanRecorder:
    """Writes frames into a recording folder as they arrive (each frame on disk before the next is taken)."""

    def __init__(self, path: str | Path, intrinsics: CameraIntrinsics, meta: dict | None = None):
        self.path = Path(path)
        (self.path / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
        self.intrinsics = intrinsics
        intrinsics.save(self.path / "intrinsics.json")
        self.meta = dict(meta or {})
        self._index_file = open(self.path / FRAME_INDEX_FILE, "w")
        self.count = 0

    def write(self, frame: RGBDFrame) -> None:
        cv2 = _cv2()
        stem = self.path / FRAMES_DIR / f"{frame.index:06d}"
        cv2.imwrite(f"{stem}_rgb.png", frame.colour[:, :, ::-1])
        depth = np.nan_to_num(frame.depth, nan=0.0, posinf=0.0)
        depth = np.where(depth < MAX_STORABLE_DEPTH_M, depth, 0.0)
        cv2.imwrite(f"{stem}_depth.png", np.round(depth / DEPTH_PNG_UNIT_M).astype(np.uint16))
        if frame.labels is not None:
            cv2.imwrite(f"{stem}_labels.png", (frame.labels.astype(np.int32) + 1).clip(0, 65535).astype(np.uint16))
        rec = {
            "index": int(frame.index),
            "timestamp": float(frame.timestamp),
            "joint_positions": [float(v) for v in frame.joint_positions],
            "T_base_cam": frame.T_base_cam.to_list(),
            "T_base_cam_true": frame.T_base_cam_true.to_list() if frame.T_base_cam_true is not None else None,
            "q_true": frame.meta.get("q_true"),
        }
        self._index_file.write(json.dumps(rec) + "\n")
        self._index_file.flush()
        self.count += 1

    def close(self, extra_meta: dict | None = None) -> None:
        if self._index_file.closed:
            return
        self._index_file.close()
        meta = {**self.meta, **(extra_meta or {}), "n_frames": self.count}
        (self.path / "meta.json").write_text(json.dumps(meta, indent=2))
        log.info("recorded %d frames to %s", self.count, self.path)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def read_recording_meta(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_dir():
        raise RecordingError(str(path), "not a folder")
    meta_path = path / "meta.json"
    if not meta_path.exists():
        raise RecordingError(str(path), "meta.json is missing (an unfinished or foreign recording?)")
    try:
        return json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise RecordingError(str(path), f"meta.json is not valid JSON: {exc}") from None


class RecordedCamera(Camera):
    """Replays a recording folder frame by frame through the Camera interface."""

    name = "recorded camera"

    def __init__(self, path: str | Path, *, with_labels: bool = True):
        self.path = Path(path)
        self.meta = read_recording_meta(self.path)
        try:
            self._intrinsics = CameraIntrinsics.load(self.path / "intrinsics.json")
        except (FileNotFoundError, KeyError, ValueError) as exc:
            raise RecordingError(str(self.path), f"intrinsics.json unreadable: {exc}") from None
        index_path = self.path / FRAME_INDEX_FILE
        if not index_path.exists():
            raise RecordingError(str(self.path), f"{FRAME_INDEX_FILE} is missing")
        self.records = []
        for n, line in enumerate(index_path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                self.records.append(json.loads(line))
            except json.JSONDecodeError:
                raise RecordingError(str(self.path), f"{FRAME_INDEX_FILE} line {n} is not valid JSON") from None
        if not self.records:
            raise RecordingError(str(self.path), "it holds no frames")
        self.with_labels = with_labels
        self._cursor = 0
        self._connected = False

    def __len__(self) -> int:
        return len(self.records)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    @property
    def is_simulated(self) -> bool:
        return self.meta.get("source", "sim") == "sim"

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def rewind(self) -> None:
        self._cursor = 0

    def load(self, i: int) -> RGBDFrame:
        """Frame number ``i`` (0-based position in the recording)."""
        cv2 = _cv2()
        rec = self.records[i]
        stem = self.path / FRAMES_DIR / f"{rec['index']:06d}"
        colour = cv2.imread(f"{stem}_rgb.png", cv2.IMREAD_COLOR)
        depth_raw = cv2.imread(f"{stem}_depth.png", cv2.IMREAD_UNCHANGED)
        if colour is None or depth_raw is None:
            raise RecordingError(str(self.path), f"frame {rec['index']}: image files missing or unreadable")
        labels = None
        if self.with_labels and Path(f"{stem}_labels.png").exists():
            labels = cv2.imread(f"{stem}_labels.png", cv2.IMREAD_UNCHANGED).astype(np.int32) - 1
        T_true = rec.get("T_base_cam_true")
        return RGBDFrame(
            colour=np.ascontiguousarray(colour[:, :, ::-1]),
            depth=depth_raw.astype(np.float32) * np.float32(DEPTH_PNG_UNIT_M),
            intrinsics=self._intrinsics,
            timestamp=float(rec["timestamp"]),
            joint_positions=np.asarray(rec["joint_positions"]),
            T_base_cam=Transform(np.asarray(rec["T_base_cam"]), "base", "cam"),
            index=int(rec["index"]),
            labels=labels,
            T_base_cam_true=Transform(np.asarray(T_true), "base", "cam") if T_true is not None else None,
            meta={"q_true": rec.get("q_true"), "source": str(self.path)},
        )

    def read(self, timeout_s: float = 1.0) -> RGBDFrame | None:
        if self._cursor >= len(self.records):
            return None
        frame = self.load(self._cursor)
        self._cursor += 1
        return frame
