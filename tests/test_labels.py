"""Contact labels: one object-fixed point, on the object's surface when the surface is known."""

import numpy as np
import pytest
import trimesh

from lerobot_affordtraj.affordance.labels import (
    label_frames,
    nearest_surface_point,
    object_fixed_contacts,
    to_object_frame,
)
from lerobot_affordtraj.constants import (
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_TARGET_POSE,
)


def test_nearest_surface_point_projects_outside_and_inside_points_onto_the_box():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04]).triangles
    np.testing.assert_allclose(
        nearest_surface_point(box, [0.001, 0.05, 0.003]), [0.001, 0.02, 0.003], atol=1e-9
    )
    # A point inside (a TCP between open fingers) goes to the nearest face, not the centre.
    np.testing.assert_allclose(
        nearest_surface_point(box, [0.001, 0.002, 0.015]), [0.001, 0.002, 0.02], atol=1e-9
    )
    with pytest.raises(ValueError, match="no triangles"):
        nearest_surface_point(np.zeros((0, 3, 3)), [0, 0, 0])


def test_surface_label_is_object_fixed_and_on_the_surface():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04]).triangles
    # the object slides 3 cm in x and turns 90 degrees about z; the tool touches it at step 1 from -x
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    poses = np.array([[0.1, 0, 0.02, 1, 0, 0, 0], [0.1, 0, 0.02, 1, 0, 0, 0], [0.13, 0, 0.02, *q]])
    labels = object_fixed_contacts(poses, np.array([0.07, 0.003, 0.02]), k=1, surface=box)
    np.testing.assert_allclose(labels[1], [0.08, 0.003, 0.02], atol=1e-9)  # on the -x face
    local = np.stack([to_object_frame(p, c) for p, c in zip(poses, labels)])
    np.testing.assert_allclose(local, np.tile(local[0], (3, 1)), atol=1e-9)
    np.testing.assert_allclose(labels[2], [0.13 - 0.003, -0.02, 0.02], atol=1e-9)  # turned with the box
    # without a surface the touching point itself is the label
    np.testing.assert_allclose(object_fixed_contacts(poses, np.array([0.07, 0, 0.02]), 1)[1], [0.07, 0, 0.02])


def test_label_frames_first_pose_target_and_clipped_futures():
    """The one labeller of both converters: the target frame is the first pose when none is given, futures
    are the next H steps with the last one repeated past the end."""
    t, h = 5, 4
    poses = np.zeros((t, 7))
    poses[:, 0] = np.arange(t) * 0.01
    poses[:, 3] = 1.0
    contacts = object_fixed_contacts(poses, np.array([0.0, 0.0, 0.02]), 1)
    frames = label_frames(
        np.zeros((t, 8, 6)), np.zeros((t, 3)), poses, poses[:, :3], np.zeros((t, 4)), contacts, h
    )
    assert len(frames) == t and all(v.dtype == np.float32 for f in frames for v in f.values())
    np.testing.assert_array_equal(frames[3][OBS_TARGET_POSE], poses[0].astype(np.float32))
    np.testing.assert_allclose(
        frames[3][OBS_OBJECT_POSE_TRAJECTORY][:, 0], [0.04, 0.04, 0.04, 0.04], atol=1e-7
    )
    # touched at step 1 (x = 0.01) at x = 0: the object-fixed point is 1 cm behind the centre
    np.testing.assert_allclose(frames[0][OBS_AFFORDANCE_TRAJECTORY][:, 0], [0.0, 0.01, 0.02, 0.03], atol=1e-7)
    targets = np.tile(np.array([1, 2, 3, 1, 0, 0, 0.0]), (t, 1))
    moved = label_frames(
        np.zeros((t, 8, 6)),
        np.zeros((t, 3)),
        poses,
        poses[:, :3],
        np.zeros((t, 4)),
        contacts,
        h,
        target_poses=targets,
    )
    np.testing.assert_array_equal(moved[2][OBS_TARGET_POSE], targets[2].astype(np.float32))
