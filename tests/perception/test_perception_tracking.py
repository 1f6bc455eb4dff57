"""ICP pose tracking on partial single-view clouds of exact synthetic RGB-D frames; object-lost paths;
the FoundationPose adapter's error paths; 4x4 <-> 7-D pose conversion."""

import numpy as np
import pytest
import torch

from lerobot_affordtraj.geometry.camera import PinholeCamera, depth_to_meters, object_points
from lerobot_affordtraj.geometry.se3 import matrix_to_pose, pose_to_matrix, pose_to_matrix_np
from lerobot_affordtraj.perception import (
    FoundationPoseTrackerConfig,
    IcpPoseTrackerConfig,
    TrackingLostError,
    make_segmenter,
    make_tracker,
)

from .rgbd_scenes import Box, make_camera, pose_errors, render, rotation, transform

RED = (200, 30, 30)
DISTRACTOR = Box(transform(rotation((0, 0, 1), -0.2), (-0.05, 0.14, 0.03)), (0.03, 0.05, 0.03), (30, 170, 40))
#: Stated tolerances (the measured errors are ~0.1 mm / ~0.1 deg; see the test output on failure).
MAX_TRANSLATION_ERROR, MAX_ROTATION_ERROR_DEG = 0.002, 2.0


def expected_poses(box_poses: list[np.ndarray], first_pose: np.ndarray) -> list[np.ndarray]:
    """The tracker's object frame (first cloud's centroid, world axes) carried by the true box motion."""
    offset = np.linalg.inv(box_poses[0]) @ pose_to_matrix_np(first_pose)
    return [matrix_to_pose(b @ offset) for b in box_poses]


def run_tracker(tracker, clouds):
    poses = [tracker.init(clouds[0])]
    fitness = [tracker.fitness]
    for cloud in clouds[1:]:
        poses.append(tracker.track(cloud))
        fitness.append(tracker.fitness)
    return poses, fitness


def test_icp_tracks_a_6dof_motion_from_partial_views():
    # A 8 x 6 x 10 cm box held in the air: 10 frames of 4 deg/frame about a tilted axis + ~9 mm/frame.
    camera, size = make_camera()
    axis = (0.3, 1.0, 0.5)
    box_poses = [
        transform(
            rotation(axis, np.deg2rad(4.0) * k) @ rotation((0, 0, 1), 0.4),
            (0.02 + 0.008 * k, -0.03 + 0.004 * k, 0.15 + 0.003 * k),
        )
        for k in range(11)
    ]
    clouds = []
    for k, pose in enumerate(box_poses):
        _, depth, ids = render(camera, size, [Box(pose, (0.04, 0.03, 0.05), RED)], noise_m=0.0005, seed=k)
        clouds.append(object_points(depth, ids == 1, camera))  # the partial, single-view surface
    tracker = make_tracker("icp")
    poses, fitness = run_tracker(tracker, clouds)
    assert np.allclose(poses[0], np.r_[clouds[0].mean(0), 1, 0, 0, 0], atol=1e-6)
    errors = [pose_errors(p, e) for p, e in zip(poses, expected_poses(box_poses, poses[0]), strict=True)]
    assert max(t for t, _ in errors) < MAX_TRANSLATION_ERROR, errors
    assert max(r for _, r in errors) < MAX_ROTATION_ERROR_DEG, errors
    assert min(fitness) > 0.9 and tracker.frame == 10 and 0 < tracker.inlier_rmse < 0.004
    for p in poses:  # valid 7-D poses, wxyz sign-canonical
        assert (
            p.shape == (7,) and p.dtype == np.float64 and p[3] >= 0 and abs(np.linalg.norm(p[3:]) - 1) < 1e-9
        )


def test_segment_then_track_a_box_sliding_on_the_table():
    # The rollout path: tabletop segmentation ("red cube", a green distractor in view) -> cloud -> ICP.
    camera, size = make_camera()
    segmenter, tracker = make_segmenter("tabletop", camera=camera), make_tracker("icp")
    box_poses = [
        transform(rotation((0, 0, 1), 0.3 + np.deg2rad(3.0) * k), (-0.04 + 0.01 * k, -0.05 + 0.006 * k, 0.04))
        for k in range(11)
    ]
    clouds = []
    for k, pose in enumerate(box_poses):
        rgb, depth, _ = render(
            camera, size, [Box(pose, (0.04, 0.04, 0.04), RED), DISTRACTOR], noise_m=0.0005, seed=k
        )
        clouds.append(object_points(depth, segmenter.segment(rgb, depth, "red cube"), camera))
    poses, _ = run_tracker(tracker, clouds)
    errors = [pose_errors(p, e) for p, e in zip(poses, expected_poses(box_poses, poses[0]), strict=True)]
    assert max(t for t, _ in errors) < MAX_TRANSLATION_ERROR, errors
    assert max(r for _, r in errors) < MAX_ROTATION_ERROR_DEG, errors


def test_tracking_lost_when_the_box_leaves_the_view():
    camera, size = make_camera()
    tracker = make_tracker("icp", min_points=300)
    lost = None
    for k in range(12):  # slides 4 cm/frame towards -y, out of the image (cut by its border from frame 7)
        _, depth, ids = render(
            camera, size, [Box(transform(trans=(0.0, -0.05 - 0.04 * k, 0.04)), (0.04,) * 3, RED)]
        )
        cloud = object_points(depth, ids == 1, camera)
        try:
            tracker.init(cloud) if k == 0 else tracker.track(cloud)
        except TrackingLostError as e:
            lost = (k, len(cloud), e)
            break
    assert lost is not None
    k, n, error = lost
    assert error.frame == k == tracker.frame and error.num_points == n < 300 and error.fitness is None
    assert error.backend == "icp"
    assert f"frame {k}" in str(error) and "min_points=300" in str(error) and "reset() + init()" in str(error)
    with pytest.raises(TrackingLostError, match=f"frame {k + 1}: its cloud has 0 points"):
        tracker.track(np.zeros((0, 3)))  # entirely gone (an empty mask)


def test_low_fitness_is_lost_and_the_last_good_state_is_kept():
    camera, size = make_camera()
    box = lambda x: Box(transform(trans=(x, 0.0, 0.04)), (0.04, 0.04, 0.04), RED)
    clouds = []
    for x in (0.0, 0.005, 0.01):
        _, depth, ids = render(camera, size, [box(x)])
        clouds.append(object_points(depth, ids == 1, camera))
    tracker = make_tracker("icp", min_fitness=0.6)
    tracker.init(clouds[0])
    tracker.track(clouds[1])
    # A different object (a flat 20 x 20 cm plate) where the box was: registration cannot explain it.
    g = np.linspace(-0.1, 0.1, 60)
    plate = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    plate = np.c_[plate, np.full(len(plate), 0.002)]
    with pytest.raises(TrackingLostError) as info:
        tracker.track(plate)
    error = info.value
    assert error.frame == 2 and error.fitness < 0.6 and error.inlier_rmse is not None
    assert "fitness" in str(error) and "min_fitness=0.6" in str(error) and "frame 2" in str(error)
    # The failed frame did not corrupt the state: the next real frame is tracked (frame 3).
    pose = tracker.track(clouds[2])
    assert tracker.frame == 3 and tracker.fitness > 0.9
    assert abs(pose[0] - (clouds[0].mean(0)[0] + 0.01)) < MAX_TRANSLATION_ERROR


def test_tracker_misuse_and_bad_clouds():
    tracker = make_tracker("icp")
    cloud = np.random.default_rng(0).uniform(-0.05, 0.05, size=(500, 3))
    with pytest.raises(RuntimeError, match="call init"):
        tracker.track(cloud)
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        tracker.init(np.zeros((500, 6)))
    with pytest.raises(ValueError, match="NaN"):
        tracker.init(np.full((500, 3), np.nan))
    with pytest.raises(TrackingLostError, match="frame 0"):
        tracker.init(cloud[:10])
    tracker.init(cloud)
    assert tracker.initialized
    with pytest.raises(TrackingLostError, match="too few to register"):
        tracker.track(np.repeat(cloud[:1], 60, axis=0))  # 60 points on one spot: enough points, no shape
    tracker.reset()
    assert not tracker.initialized and tracker.fitness is None
    with pytest.raises(RuntimeError, match="call init"):
        tracker.track(cloud)


def test_foundationpose_adapter_explains_how_to_plug_it_in(tmp_path):
    with pytest.raises(ValueError, match="mesh_path is required"):
        FoundationPoseTrackerConfig()
    for options in ({}, {"repo_dir": str(tmp_path)}):
        with pytest.raises(ImportError) as info:
            make_tracker("foundationpose", mesh_path=str(tmp_path / "object.obj"), **options)
        message = str(info.value)
        for words in ("not on PyPI", "CUDA", "non-commercial", "repo_dir", "'icp'"):
            assert words in message
    with pytest.raises(ValueError, match="min_fitness"):
        IcpPoseTrackerConfig(min_fitness=0.0)


def test_pose_matrix_conversions_round_trip():
    rng = np.random.default_rng(0)
    quats = rng.normal(size=(200, 4))
    # Include rotations by ~180 deg (qw ~ 0) about each axis and the identity.
    quats[:4] = [[1e-9, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]]
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    poses = np.c_[rng.normal(size=(200, 3)), np.where(quats[:, :1] < 0, -quats, quats)]
    matrices = pose_to_matrix(torch.as_tensor(poses)).numpy()
    back = np.stack([matrix_to_pose(m) for m in matrices])
    assert np.allclose(back, poses, atol=1e-9)
    assert np.allclose(pose_to_matrix_np(back[5]), matrices[5])


def test_geometry_helpers_validate():
    metres = depth_to_meters(np.full((2, 3, 1), 1500, np.uint16))
    assert metres.shape == (2, 3) and metres.dtype == np.float32 and np.allclose(metres, 1.5)
    with pytest.raises(ValueError, match="cam_to_world must be rigid"):
        PinholeCamera(np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(
        ValueError, match="cam_to_world must be rigid"
    ):  # a scale: the calibration files' tolerance
        PinholeCamera(np.eye(3), np.diag([1.0, 1.0, 1.001, 1.0]))
    PinholeCamera(np.eye(3), np.diag([1.0, 1.0, 1.00001, 1.0]))  # 5 written decimals pass, as in the files
    with pytest.raises(ValueError, match="positive focal"):
        PinholeCamera(np.zeros((3, 3)))
    camera = PinholeCamera(np.array([[100.0, 0, 2], [0, 100, 1.5], [0, 0, 1]]))
    mask = np.zeros((3, 4), bool)
    mask[1, 2] = True
    assert np.allclose(object_points(np.ones((3, 4), np.float32), mask, camera), [[0.0, -0.005, 1.0]])
    with pytest.raises(ValueError, match="same"):
        object_points(np.ones((3, 4), np.float32), mask[:, :3], camera)
    assert object_points(np.ones((3, 4), np.float32), np.zeros((3, 4), bool), camera).shape == (0, 3)
    # The bounding-box crop gives exactly the full back-projection's points.
    camera, size = make_camera()
    _, depth, ids = render(
        camera, size, [Box(transform(trans=(0.05, 0.02, 0.04)), (0.04,) * 3, RED), DISTRACTOR]
    )
    xyz, valid = camera.back_project(depth)
    for index in (1, 2):
        full = xyz[valid & (ids == index).reshape(-1)]
        assert np.allclose(object_points(depth, ids == index, camera), full, atol=1e-6)


def test_planar_view_switches_to_point_to_point_and_tracks():
    """One face seen head-on (the synthetic top-down box): point-to-plane ICP cannot see in-plane motion
    (every normal is +z) and reports a still object; "auto" detects the planar model and tracks the
    outline."""
    from lerobot_affordtraj.geometry.pointcloud import depth_to_points
    from lerobot_affordtraj.perception import IcpPoseTrackerConfig, make_tracker
    from lerobot_affordtraj.synthetic import SEG_BOX, SyntheticScene

    scene = SyntheticScene.sample(np.random.default_rng(0))
    cam = scene.camera

    def box_cloud(t):
        _, depth, seg = scene.render(t)
        xyz, valid = depth_to_points(depth, cam.intrinsics, cam.cam_to_world)
        return xyz[valid & (seg.reshape(-1) == SEG_BOX)].astype(np.float64)

    moved = {}
    for estimation in ("point_to_plane", "auto"):
        tracker = make_tracker(IcpPoseTrackerConfig(estimation=estimation))
        start = tracker.init(box_cloud(0))
        for t in range(1, 13):
            pose = tracker.track(box_cloud(t))
        moved[estimation] = (np.linalg.norm(pose[:3] - start[:3]), tracker.estimation)
    truth = np.linalg.norm(scene.centre(12)[:2] - scene.centre(0)[:2])
    assert moved["auto"][1] == "point_to_point"
    assert moved["point_to_plane"][0] < 0.2 * truth  # the degenerate case this guards against
    assert abs(moved["auto"][0] - truth) < 0.004, (moved, truth)
