"""The MuJoCo digital twin: kinematics, physics, rendering, sensor noise, devices and the sim commands.

Renders are small (160x120, ``sim.render_scale=0.25``) unless a test needs more.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from roboseg.errors import TrajectoryError, UnknownObjectError
from roboseg.geometry.transforms import Transform, look_at
from roboseg.interfaces.arm import JointTrajectory
from roboseg.motion.trajectory import plan_trajectory
from roboseg.objects import get_object, list_objects
from roboseg.objects.geometry import flat_pieces, piece_signed_distance
from roboseg.objects.placement import random_placement
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec
from roboseg.robot.config import RobotConfig
from roboseg.robot.model import RobotModel
from roboseg.sim.config import CameraConfig, DepthNoiseConfig, PoseErrorConfig, SimConfig
from roboseg.sim.devices import make_sim_devices
from roboseg.sim.noise import DepthNoiseModel, PoseErrorModel, stereo_sigma_m
from roboseg.sim.scene import GRIPPER_MAX_OPENING_M
from roboseg.sim.twin import DigitalTwin

SMALL = SimConfig(render_scale=0.25, shadows=False)  # shadows cost most of a CPU (llvmpipe) render
NOISELESS_CAMERA = CameraConfig(depth_noise=DepthNoiseConfig(enabled=False))
R_TOOL_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z (approach) pointing down, closing axis along base x
BOX_HALF_M = 0.02


def box_spec(half: float = BOX_HALF_M, mass: float = 0.1) -> ObjectSpec:
    return ObjectSpec("test box", (PartSpec("test box body", (ConvexPiece("box", (half, half, half),
                                                                          pos=(0.0, 0.0, half)),), mass),))


def at(x, y, yaw=0.0) -> Transform:
    return Transform.from_rotvec([0.0, 0.0, yaw], [x, y, 0.0], "base", "obj")


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel(RobotConfig())


def view_q(robot: RobotModel, target, distance=0.4, elevation=1.0, azimuth=math.pi + 0.6) -> np.ndarray:
    target = np.asarray(target, float)
    eye = target + distance * np.array([math.cos(elevation) * math.cos(azimuth),
                                        math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    return robot.ik(look_at(eye, target), frame=RobotModel.CAMERA).q


# --- kinematics ---------------------------------------------------------------------------------------------
def test_mujoco_fk_matches_pinocchio(robot):
    twin = DigitalTwin(SMALL)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 6)
        twin.set_arm_state(q)
        for ours, theirs in ((twin.flange_pose(), robot.fk(q)), (twin.tcp_pose(), robot.fk_tcp(q)),
                             (twin.camera_pose_true(), robot.fk_camera(q))):
            dt, dr = ours.distance(theirs)
            assert dt < 1e-4, f"{ours.name}: {dt * 1e3:.4f} mm at q={q}"
            assert dr < 1e-5


# --- physics ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list_objects())
def test_library_object_settles_and_stays_put(name):
    spec = get_object(name)
    T = random_placement(spec, np.random.default_rng(11))
    twin = DigitalTwin(SMALL, obj=spec, T_base_obj=T)  # settles for sim.settle_time_s
    settled = twin.object_pose()
    dt0, dr0 = settled.distance(T)
    assert dt0 < 0.01 and dr0 < math.radians(5), f"{name} moved {dt0 * 1e3:.1f} mm while settling"
    twin.step(1.0)
    dt, dr = twin.object_pose().distance(settled)
    assert dt < 0.005, f"{name} drifted {dt * 1e3:.2f} mm in 1 s"
    assert dr < math.radians(2.0), f"{name} rotated {math.degrees(dr):.2f} deg in 1 s"
    assert twin.object_pose().translation[2] > -0.002  # on the table, not sinking through it


def test_gripper_closes_on_4cm_box_and_holds_it_through_a_10cm_lift(robot):
    twin = DigitalTwin(SMALL, obj=box_spec(), T_base_obj=at(0.45, 0.10, 0.3))
    dev = make_sim_devices(twin, seed=0, pose_error=PoseErrorConfig(enabled=False))
    centre = np.array([0.45, 0.10, BOX_HALF_M])
    R = Transform.from_rotvec([0.0, 0.0, 0.3]).rotation @ R_TOOL_DOWN  # close across the box's x faces
    tcp = lambda z: Transform.from_rt(R, [centre[0], centre[1], z], "base", "tcp")  # noqa: E731
    q_pre = robot.ik(tcp(centre[2] + 0.12)).q
    q_grasp = robot.ik(tcp(centre[2]), q_current=q_pre).q
    q_lift = robot.ik(tcp(centre[2] + 0.10), q_current=q_grasp).q
    twin.set_arm_state(q_pre)
    with dev:
        assert dev.gripper.open().width_m == pytest.approx(GRIPPER_MAX_OPENING_M, abs=1e-3)
        assert dev.arm.execute(plan_trajectory([q_pre, q_grasp], robot.cfg))
        state = dev.gripper.close(force_n=40.0)
        assert state.object_detected and not state.moving
        assert state.width_m == pytest.approx(2 * BOX_HALF_M, abs=0.003)
        assert twin.pad_contacts() == {"left": [0], "right": [0]}
        z0 = twin.object_pose().translation[2]
        assert dev.arm.execute(plan_trajectory([dev.arm.joint_positions(), q_lift], robot.cfg))
        dev.arm.hold(0.5)
    lift = twin.object_pose().translation[2] - z0
    assert lift == pytest.approx(0.10, abs=0.005), f"lifted {lift * 1e3:.1f} mm of 100 mm"
    assert twin.pad_contacts() == {"left": [0], "right": [0]}
    assert twin.gripper_force() == pytest.approx(40.0, rel=0.05)


def test_arm_tracks_trajectory_and_calls_back_every_control_period(robot):
    twin = DigitalTwin(SMALL)
    q0, q1 = np.array(robot.home_q), np.array(robot.home_q) + np.array([0.4, -0.2, 0.3, 0.2, -0.3, 0.5])
    traj = plan_trajectory([q0, q1], robot.cfg)
    arm = make_sim_devices(twin).arm
    times = []
    with arm:
        assert arm.execute(traj, on_step=times.append)
        arm.hold(0.2)
    assert np.max(np.abs(twin.joint_positions() - q1)) < 1e-3
    assert np.allclose(np.diff(times), twin.control_period)
    assert times[-1] == pytest.approx(traj.duration, abs=twin.control_period)
    far = JointTrajectory(np.array([0.0, 1.0]), np.vstack([q0, q1]))
    with arm, pytest.raises(TrajectoryError, match="away from the arm"):
        arm.execute(far)


# --- rendering ----------------------------------------------------------------------------------------------
def _union_distance(spec: ObjectSpec, points_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|signed distance| of object-frame points to the union of the pieces, and the part of the nearest piece."""
    flat = flat_pieces(spec)
    sd = np.stack([piece_signed_distance(p, points_obj) for _, p in flat], axis=1)
    nearest = np.argmin(np.abs(sd), axis=1)
    parts = np.array([i for i, _ in flat])[nearest]
    return np.abs(sd.min(axis=1)), parts


@pytest.mark.parametrize("name", ["mug", "kettle"])
def test_backprojected_noiseless_depth_lies_on_ground_truth_surface(robot, name):
    spec = get_object(name)
    twin = DigitalTwin(SMALL, obj=spec, T_base_obj=at(0.45, 0.10, 0.8), camera=NOISELESS_CAMERA)
    twin.set_arm_state(view_q(robot, twin.object_pose().apply([0, 0, 0.05])))
    out = twin.render()
    assert out.depth.shape == (120, 160) and out.colour.shape == (120, 160, 3)
    pts, pix = out.intrinsics.backproject(out.depth, out.labels >= 0)
    assert len(pts) > 300, "object hardly in view"
    T_obj_cam = twin.object_pose().inverse() @ twin.camera_pose_true()
    dist, nearest_part = _union_distance(spec, T_obj_cam.apply(pts))
    assert np.median(dist) < 1e-3, f"median {np.median(dist) * 1e3:.3f} mm"
    assert np.percentile(dist, 95) < 2e-3
    # each labelled pixel shows the part whose surface it lies on
    labels = out.labels[pix[:, 0], pix[:, 1]]
    assert np.mean(labels == nearest_part) > 0.97


def test_robot_and_table_pixels_are_background(robot):
    twin = DigitalTwin(SMALL)  # no object: nothing may carry a part label
    twin.set_arm_state(view_q(robot, [0.45, 0.1, 0.0]))
    out = twin.render()
    assert np.all(out.labels == -1)
    assert np.count_nonzero(out.depth > 0) > 0.9 * out.depth.size  # the table fills the view
    assert np.any((out.depth > 0) & (out.depth < 0.2)), "the fingertips should be in view, close to the lens"


# --- noise -------------------------------------------------------------------------------------------------
def test_depth_noise_grows_with_distance_squared():
    cfg = DepthNoiseConfig(quantisation_m=0.0, dropout_rate=0.0, max_range_m=5.0)
    intr = CameraConfig().intrinsics.to_intrinsics().scaled(0.25)
    stds = []
    distances = np.array([0.3, 0.6, 1.2, 2.4])
    for z in distances:
        model = DepthNoiseModel(cfg, np.random.default_rng(0), fx_px=615.0)
        flat = np.full((intr.height, intr.width), z, dtype=np.float32)
        noisy = model.apply(flat, intr)
        assert np.all(noisy > 0)
        stds.append(np.std(noisy - z))
    stds = np.array(stds)
    expected = stereo_sigma_m(distances, cfg, 615.0)
    assert np.allclose(stds, expected, rtol=0.05)
    ratio = stds / distances ** 2
    assert np.ptp(ratio) / ratio.mean() < 0.1  # sigma / z^2 is constant


def test_depth_noise_quantises_and_invalidates():
    intr = CameraConfig().intrinsics.to_intrinsics().scaled(0.25)
    model = DepthNoiseModel(DepthNoiseConfig(dropout_rate=0.0), np.random.default_rng(1), fx_px=615.0)
    h, w = intr.height, intr.width
    step = np.full((h, w), 0.5, dtype=np.float32)
    step[:, w // 2:] = 0.8  # a 30 cm jump between two fronto-parallel planes
    noisy = model.apply(step, intr)
    valid = noisy > 0
    assert np.allclose(noisy[valid] / 0.001, np.round(noisy[valid] / 0.001), atol=1e-3)  # 1 mm steps
    assert not valid[:, w // 2 - 1].any() and not valid[:, w // 2].any()  # the edge is gone
    assert valid[:, : w // 2 - 1].all() and valid[:, w // 2 + 1:].all()
    too_close = np.full((h, w), 0.15, dtype=np.float32)
    assert not model.apply(too_close, intr).any()
    # a plane tilted 85 deg from fronto-parallel: incidence is grazing near the image centre row
    tilt = math.radians(85.0)
    n = np.array([0.0, -math.sin(tilt), -math.cos(tilt)])  # unit normal facing the camera, through (0, 0, 1)
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    rays = np.stack(np.broadcast_arrays((u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones((h, w))), -1)
    z = (n @ np.array([0.0, 0.0, 1.0])) / (rays @ n)  # depth along +z of the ray through each pixel
    z = np.where(z > 0, z, 0.0).astype(np.float32)
    incidence = np.degrees(np.arccos(np.abs(rays @ n) / np.linalg.norm(rays, axis=-1)))
    noisy = model.apply(z, intr)
    in_range = (z > 0.3) & (z < 2.5)
    inner = np.zeros_like(in_range)
    inner[2:-2, 2:-2] = True
    steep, moderate = in_range & inner & (incidence > 81.0), in_range & inner & (incidence < 75.0)
    assert steep.sum() > 50 and moderate.sum() > 50
    assert np.mean(noisy[steep] == 0) > 0.95
    assert np.mean(noisy[moderate] > 0) > 0.95


def test_pose_error_has_the_configured_size_and_reaches_the_frames(robot):
    cfg = PoseErrorConfig(joint_noise_std_rad=0.0, hand_eye_translation_mm=2.0, hand_eye_rotation_deg=0.5)
    err = PoseErrorModel(cfg, seed=5)
    dt, dr = err.hand_eye_error
    assert dt == pytest.approx(0.002) and dr == pytest.approx(math.radians(0.5))
    twin = DigitalTwin(SMALL)
    twin.set_arm_state(view_q(robot, [0.45, 0.1, 0.0]))
    dev = make_sim_devices(twin, seed=5, pose_error=cfg)
    with dev.camera as cam:
        f = cam.read()
    assert f.T_base_cam.distance(f.T_base_cam_true) == pytest.approx((dt, dr), rel=1e-6)
    noisy = PoseErrorModel(PoseErrorConfig(joint_noise_std_rad=1e-3), seed=0)
    reads = np.array([noisy.read_joints(np.zeros(6)) for _ in range(400)])
    assert np.std(reads) == pytest.approx(1e-3, rel=0.1)


def test_same_seed_same_frame_different_seed_different_noise(robot):
    spec = get_object("mug")

    def frame(seed):
        twin = DigitalTwin(SMALL, obj=spec, T_base_obj=random_placement(spec, np.random.default_rng(seed)))
        twin.set_arm_state(view_q(robot, twin.object_pose().apply([0, 0, 0.05])))
        with make_sim_devices(twin, seed=seed).camera as cam:
            return cam.read()

    a, b, c = frame(3), frame(3), frame(4)
    assert np.array_equal(a.colour, b.colour) and np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.labels, b.labels) and np.array_equal(a.joint_positions, b.joint_positions)
    assert a.T_base_cam == b.T_base_cam
    assert not np.array_equal(a.depth, c.depth)
    assert a.meta["simulated"] and (a.labels >= 0).any()
    valid = a.depth > 0
    assert 0.5 < valid.mean() < 1.0  # noise invalidates some pixels, not most


# --- devices say they are simulated ---------------------------------------------------------------------------
def test_simulated_devices_say_so(caplog):
    twin = DigitalTwin(SMALL)
    dev = make_sim_devices(twin)
    with caplog.at_level("INFO"), dev:
        assert all(d.is_simulated and d.is_connected for d in (dev.arm, dev.gripper, dev.camera))
    assert sum("SIMULATED" in r.message for r in caplog.records) == 3


# --- commands -----------------------------------------------------------------------------------------------
def test_sim_objects_json(capsys):
    from roboseg_app.cli import main

    assert main(["sim", "objects", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == list_objects()
    pot = next(r for r in rows if r["name"] == "double_handle_pot")
    assert [p["name"] for p in pot["parts"]].count("pot handle") == 2


def test_sim_snapshot_writes_every_file(tmp_path, capsys):
    from roboseg.sim.snapshot import read_gt_surface_ply
    from roboseg_app.cli import main

    out = tmp_path / "snap"
    assert main(["sim", "snapshot", "--object", "mug", "--seed", "2", "--out", str(out),
                 "--set", "sim.render_scale=0.25"]) == 0
    depth, labels = np.load(out / "depth.npy"), np.load(out / "labels.npy")
    assert depth.dtype == np.float32 and depth.shape == (120, 160)
    assert np.issubdtype(labels.dtype, np.integer) and set(np.unique(labels)) <= {-1, 0, 1}
    assert {0, 1} <= set(np.unique(labels)), "both mug parts should be in view"
    meta = json.loads((out / "meta.json").read_text())
    assert meta["object"] == "mug" and meta["part_names"] == ["mug body", "mug handle"] and meta["seed"] == 2
    assert np.array(meta["T_base_cam"]).shape == (4, 4)
    intr = json.loads((out / "intrinsics.json").read_text())
    assert intr["width"] == 160 and intr["fx"] == pytest.approx(615.0 / 4)
    for f in ("rgb.png", "labels.png"):
        assert (out / f).stat().st_size > 1000
    pts, part_ids = read_gt_surface_ply(out / "gt_surface.ply")
    assert len(pts) == meta["gt_surface_points"] and set(np.unique(part_ids)) == {0, 1}
    T_base_obj = np.array(meta["T_base_obj"])
    assert np.allclose(pts.mean(axis=0)[:2], T_base_obj[:2, 3], atol=0.03)  # around the placed mug, base frame


def test_unknown_object_fails_clearly(tmp_path, capsys):
    from roboseg_app.cli import main

    with pytest.raises(UnknownObjectError):
        DigitalTwin(SMALL, obj=get_object("teapot"))
    assert main(["sim", "snapshot", "--object", "teapot", "--seed", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown object 'teapot'" in err and "mug" in err
    assert main(["sim", "snapshot", "--seed", "0", "--out", str(tmp_path)]) == 2
    assert "--object" in capsys.readouterr().err


def test_full_close_squeezes_a_thin_plate_with_the_force_limit(robot):
    plate = ObjectSpec("plate", (PartSpec("plate", (ConvexPiece("box", (0.001, 0.03, 0.02), pos=(0, 0, 0.02)),),
                                          0.05),))
    twin = DigitalTwin(SMALL, obj=plate, T_base_obj=at(0.45, 0.10))
    twin.set_arm_state(robot.ik(Transform.from_rt(R_TOOL_DOWN, [0.45, 0.10, 0.025], "base", "tcp")).q)
    with make_sim_devices(twin).gripper as gripper:
        state = gripper.close(force_n=30.0)
        assert state.object_detected and state.width_m < 0.002
        assert twin.gripper_force() == pytest.approx(30.0, rel=0.02)
        assert twin.pad_contacts() == {"left": [0], "right": [0]}
        assert not gripper.open().object_detected
