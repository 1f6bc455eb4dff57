"""The weight-free tabletop segmenter on exact synthetic RGB-D frames (and its geometry/colour pieces)."""

import numpy as np
import pytest

from lerobot_affordtraj.geometry.camera import PinholeCamera
from lerobot_affordtraj.perception import ObjectLostError, TabletopSegmenterConfig, make_segmenter
from lerobot_affordtraj.perception.segmentation import TabletopSegmenter
from lerobot_affordtraj.perception.tabletop import (
    COLOR_NAMES,
    color_names,
    fit_table_plane,
    parse_tabletop_prompt,
    voxel_clusters,
)
from lerobot_affordtraj.synthetic import SEG_BOX, SyntheticScene

from .rgbd_scenes import Box, iou, make_camera, render, rotation, transform

RED = Box(transform(rotation((0, 0, 1), 0.3), (0.0, -0.08, 0.04)), (0.04, 0.04, 0.04), (200, 30, 30))
GREEN = Box(transform(rotation((0, 0, 1), -0.2), (-0.05, 0.1, 0.03)), (0.03, 0.05, 0.03), (30, 170, 40))


@pytest.fixture(scope="module")
def two_boxes():
    """An oblique view of a red 8 cm cube and a smaller green box on a grey checker table."""
    camera, size = make_camera()
    rgb, depth, ids = render(camera, size, [RED, GREEN])
    return camera, rgb, depth, ids


def above_cut(ids, index, depth, camera, min_height):
    """Ground-truth pixels of box `index` at least `min_height` above the
    table (what the segmenter may keep)."""
    xyz, valid = camera.back_project(depth)
    return (ids == index) & valid.reshape(ids.shape) & (xyz[:, 2].reshape(ids.shape) >= min_height)


def test_finds_the_box_of_the_project_synthetic_scene():
    # SyntheticScene (the project's top-down, ray-cast scene): a textured 10 cm box on an infinite table.
    scene = SyntheticScene.sample(np.random.default_rng(3))
    rgb, depth, seg = scene.render(0)
    camera = PinholeCamera(scene.camera.intrinsics, scene.camera.cam_to_world)
    mask = make_segmenter("tabletop", camera=camera).segment(rgb, depth, "largest")
    assert mask.shape == depth.shape and mask.dtype == bool
    # Only the lowest 1 cm (min_height_m) of the sides may be missing; seen from the top that is little.
    assert iou(mask, seg == SEG_BOX) >= 0.9


def test_colour_size_and_position_select_the_right_box(two_boxes):
    camera, rgb, depth, ids = two_boxes
    segmenter = TabletopSegmenter(TabletopSegmenterConfig(), camera=camera)
    cut = segmenter.config.min_height_m + segmenter.config.plane_threshold_m
    red = segmenter.segment(rgb, depth, "red cube")
    # IoU bounds: >= 0.9 against every visible pixel of the box (the mask omits the lowest 1 cm of its
    # sides), >= 0.95 against the pixels above that cut (plus the RANSAC plane tolerance).
    assert iou(red, ids == 1) >= 0.9
    assert iou(red, above_cut(ids, 1, depth, camera, cut)) >= 0.95
    assert not (red & (ids == 2)).any()
    green = segmenter.segment(rgb, depth, "the GREEN box")
    assert iou(green, ids == 2) >= 0.88 and not (green & (ids == 1)).any()
    assert np.array_equal(segmenter.segment(rgb, depth, "largest"), red)
    assert np.array_equal(segmenter.segment(rgb, depth, "nearest to (-0.05, 0.1, 0.03)"), green)
    assert np.array_equal(segmenter.segment(rgb, depth, "red nearest -0.05 0.1 0.03"), red)
    assert len(segmenter.last_clusters) == 2
    normal = segmenter.last_plane[:3]
    assert normal[2] > 0.999  # the table normal points up, towards the camera


def test_colour_mismatch_reports_what_was_found(two_boxes):
    camera, rgb, depth, _ = two_boxes
    with pytest.raises(ObjectLostError) as info:
        make_segmenter("tabletop", camera=camera).segment(rgb, depth, "yellow mug")
    message = str(info.value)
    assert "'yellow mug'" in message and "tabletop" in message
    assert "mostly red" in message and "mostly green" in message and "min_color_fraction" in message
    assert info.value.backend == "tabletop" and info.value.prompt == "yellow mug"


def test_object_lost_when_the_box_leaves_the_view():
    camera, size = make_camera()
    segmenter = make_segmenter("tabletop", camera=camera)
    gone = Box(
        transform(trans=(0.0, 0.9, 0.04)), (0.04, 0.04, 0.04), (200, 30, 30)
    )  # beside the table, unseen
    rgb, depth, ids = render(camera, size, [gone])
    assert not (ids == 1).any()
    with pytest.raises(ObjectLostError, match="no point lies .* above the table"):
        segmenter.segment(rgb, depth, "red cube")
    # Half out of the image: found, but under a large minimum size it counts as lost.
    edge = Box(transform(trans=(0.0, -0.40, 0.04)), (0.04, 0.04, 0.04), (200, 30, 30))
    rgb, depth, ids = render(camera, size, [edge])
    visible = int((ids == 1).sum())
    assert 0 < visible < 1000 and (ids[:, 0] == 1).any()  # cut by the image border
    assert segmenter.segment(rgb, depth, "red").sum() > 0
    strict = make_segmenter("tabletop", camera=camera, min_mask_pixels=visible + 1)
    with pytest.raises(ObjectLostError, match="min_mask_pixels"):
        strict.segment(rgb, depth, "red")
    # A truncated object can mislead the tracker: border_margin_px reports it as lost.
    with pytest.raises(ObjectLostError, match="reaches the image border"):
        make_segmenter("tabletop", camera=camera, border_margin_px=2).segment(rgb, depth, "red")
    rgb, depth, _ = render(camera, size, [RED])
    assert make_segmenter("tabletop", camera=camera, border_margin_px=2).segment(rgb, depth, "red").any()


def test_no_table_and_no_depth_are_object_lost(two_boxes):
    camera, rgb, depth, _ = two_boxes
    with pytest.raises(ObjectLostError, match="pixels have depth"):
        make_segmenter("tabletop", camera=camera).segment(rgb, np.zeros_like(depth), "red")
    # The same frame under a camera pose that turns the table into a wall: no plane within 20 deg of z.
    tilted = camera.cam_to_world.copy()
    tilted[:3, :3] = rotation((1, 0, 0), np.pi / 2) @ tilted[:3, :3]
    with pytest.raises(ObjectLostError, match="no table plane found"):
        make_segmenter("tabletop").segment(rgb, depth, "red", camera=PinholeCamera(camera.intrinsics, tilted))


def test_given_table_plane_and_workspace_box(two_boxes):
    camera, rgb, depth, ids = two_boxes
    fitted = make_segmenter("tabletop", camera=camera).segment(rgb, depth, "largest")
    given = make_segmenter("tabletop", camera=camera, table_plane=(0.0, 0.0, -2.0, 0.0)).segment(
        rgb, depth, "largest"
    )
    assert iou(given, fitted) > 0.97  # sign and scale of the given plane do not matter
    # A workspace box around the green box only: "largest" is then the green one.
    boxed = make_segmenter(
        "tabletop", camera=camera, workspace_min=(-0.2, 0.03, -0.1), workspace_max=(0.1, 0.3, 0.3)
    )
    assert iou(boxed.segment(rgb, depth, "largest"), ids == 2) >= 0.88


def test_input_errors_name_the_fix(two_boxes):
    camera, rgb, depth, _ = two_boxes
    segmenter = make_segmenter("tabletop", camera=camera)
    with pytest.raises(ValueError, match="uint8"):
        segmenter.segment(rgb.astype(np.float32), depth, "red")
    with pytest.raises(ValueError, match="depth_to_meters"):
        segmenter.segment(rgb, (depth * 1000).astype(np.uint16), "red")
    with pytest.raises(ValueError, match="align depth to colour"):
        segmenter.segment(rgb, depth[:-1], "red")
    with pytest.raises(ValueError, match="camera geometry"):
        make_segmenter("tabletop").segment(rgb, depth, "red")
    with pytest.raises(ValueError, match="selects nothing"):
        segmenter.segment(rgb, depth, "mug")
    assert segmenter.segment(rgb, depth[..., None], "red").shape == depth.shape  # (H, W, 1) depth is fine


def test_prompt_grammar():
    q = parse_tabletop_prompt("  Red Cube ")
    assert (q.color, q.nearest, q.ranking) == ("red", None, "largest")
    q = parse_tabletop_prompt("grey nearest to [0.4, -1e-1, .05]")
    assert (q.color, q.nearest, q.ranking) == ("gray", (0.4, -0.1, 0.05), "nearest")
    assert parse_tabletop_prompt("biggest").ranking == "largest"
    assert parse_tabletop_prompt("pink thing").color == "magenta"
    for bad, match in [
        ("a mug", "selects nothing"),
        ("", "selects nothing"),
        ("red or blue", "several colours"),
        ("nearest 0.1 0.2", "three numbers"),
        ("largest nearest 1 2 3", "not both"),
    ]:
        with pytest.raises(ValueError, match=match):
            parse_tabletop_prompt(bad)


def test_colour_names():
    colours = np.array(
        [
            [200, 30, 30],
            [240, 140, 20],
            [230, 220, 40],
            [30, 170, 40],
            [30, 200, 210],
            [30, 60, 200],
            [120, 40, 180],
            [220, 40, 160],
            [240, 240, 240],
            [128, 128, 128],
            [20, 20, 20],
        ],
        dtype=np.uint8,
    )
    assert [COLOR_NAMES[i] for i in color_names(colours)] == list(COLOR_NAMES)
    # Shading (darker / brighter) keeps the name.
    assert [COLOR_NAMES[i] for i in color_names((colours[:1] * np.array([[0.6]])).astype(np.uint8))] == [
        "red"
    ]


def test_voxel_clusters_are_connected_components():
    rng = np.random.default_rng(0)
    blob = rng.uniform(0, 0.05, size=(500, 3))
    far = blob + [0.2, 0, 0]
    labels, voxels = voxel_clusters(np.concatenate([blob, far]), 0.01)
    assert voxels.size == 2 and len(set(labels[:500])) == 1 and labels[0] != labels[-1]
    # A chain of points 8 mm apart is one cluster at 1 cm voxels, and falls apart at 2 mm voxels.
    chain = np.stack([np.arange(40) * 0.008, np.zeros(40), np.zeros(40)], axis=1)
    assert voxel_clusters(chain, 0.01)[1].size == 1
    assert voxel_clusters(chain, 0.002)[1].size == 40
    assert voxel_clusters(np.zeros((0, 3)), 0.01)[0].size == 0


def test_plane_fit_respects_the_normal_hint():
    rng = np.random.default_rng(1)
    floor = np.c_[rng.uniform(-1, 1, (3000, 2)), rng.normal(0, 0.001, 3000)]
    wall = np.c_[rng.uniform(-1, 1, 5000), np.full(5000, 1.0), rng.uniform(0, 2, 5000)]  # the larger plane
    points = np.concatenate([floor, wall])
    kwargs = {"threshold": 0.005, "iterations": 100, "sample_points": 2000, "max_tilt_deg": 20.0}
    plane, fraction = fit_table_plane(
        points, normal_hint=np.array([0, 0, 1.0]), rng=np.random.default_rng(0), **kwargs
    )
    assert abs(plane[2]) > 0.999 and abs(plane[3]) < 0.002 and 0.3 < fraction < 0.45
    plane, _ = fit_table_plane(points, normal_hint=None, rng=np.random.default_rng(0), **kwargs)
    assert abs(plane[1]) > 0.999  # without the hint: the wall
