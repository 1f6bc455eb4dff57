"""Contact labels: one object-fixed point, on the object's surface when the surface is known."""

import numpy as np
import pytest
import trimesh

from lerobot_affordtraj.affordance.labels import nearest_surface_point, object_fixed_contacts, to_object_frame


def test_nearest_surface_point_projects_outside_and_inside_points_onto_the_box():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04]).triangles
    np.testing.assert_allclose(nearest_surface_point(box, [0.001, 0.05, 0.003]), [0.001, 0.02, 0.003], atol=1e-9)
    # A point inside (a TCP between open fingers) goes to the nearest face, not the centre.
    np.testing.assert_allclose(nearest_surface_point(box, [0.001, 0.002, 0.015]), [0.001, 0.002, 0.02], atol=1e-9)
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
