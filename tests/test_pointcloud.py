"""prepare_point_cloud: invalid points dropped, crop, segmentation, exact FPS, no zero padding."""

import logging

import numpy as np
import pytest
import torch

from lerobot_affordtraj.geometry.pointcloud import (
    farthest_point_sample,
    farthest_point_sample_torch,
    prepare_point_cloud,
)


def _cloud(m=2000, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, size=(m, 3)).astype(np.float32), rng.integers(
        0, 256, size=(m, 3), dtype=np.uint8
    )


def test_fpsample_and_torch_fps_agree():
    xyz, _ = _cloud(1500)
    a = farthest_point_sample(xyz, 128)
    b = farthest_point_sample_torch(torch.from_numpy(xyz), 128).numpy()
    assert a[0] == 0 and b[0] == 0
    assert len(set(a.tolist())) == 128
    np.testing.assert_array_equal(a, b)


def test_fps_spreads_points_better_than_random():
    xyz, _ = _cloud(4000)
    idx = farthest_point_sample(xyz, 64)

    def min_pairwise(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p)) * 10
        return d.min()

    rand = np.random.default_rng(1).choice(4000, 64, replace=False)
    assert min_pairwise(xyz[idx]) > 2 * min_pairwise(xyz[rand])


def test_invalid_points_crop_and_segmentation_are_removed():
    xyz, rgb = _cloud(3000)
    xyz[:100] = np.nan
    valid = np.ones(3000, bool)
    valid[100:200] = False
    seg = np.where(np.arange(3000) % 2 == 0, 18, 16)
    out = prepare_point_cloud(
        xyz,
        rgb,
        64,
        workspace_min=(-0.5, -0.5, -0.5),
        workspace_max=(0.5, 0.5, 0.5),
        valid_mask=valid,
        segmentation=seg,
        keep_segmentation_ids=[18],
    )
    assert out.shape == (64, 6) and out.dtype == np.float32
    assert np.isfinite(out).all()
    assert (np.abs(out[:, :3]) <= 0.5).all()
    assert (out[:, 3:] >= 0).all() and (out[:, 3:] <= 1).all()  # uint8 rgb scaled to [0, 1]
    kept_rows = {tuple(np.round(r, 5)) for r in out[:, :3]}
    allowed = {tuple(np.round(xyz[i], 5)) for i in range(200, 3000) if seg[i] == 18}
    assert kept_rows <= allowed
    assert len(kept_rows) == 64  # exact FPS: no duplicates when enough points


def test_fewer_valid_points_than_n_resamples_with_warning_no_zero_padding(caplog, monkeypatch):
    from lerobot_affordtraj.geometry import pointcloud

    monkeypatch.setattr(pointcloud, "_RESAMPLED_CLOUDS", 0)  # the first such cloud of the process warns
    xyz, rgb = _cloud(40)
    xyz += 3.0  # no point near the origin, so a zero row would stand out
    with caplog.at_level(logging.WARNING):
        out = prepare_point_cloud(xyz, rgb, 100)
    assert "only 40 valid points" in caplog.text
    assert out.shape == (100, 6)
    assert not (np.abs(out[:, :3]) < 1e-6).all(axis=1).any()
    assert {tuple(r) for r in out[:, :3].tolist()} == {tuple(r) for r in xyz.tolist()}
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        for _ in range(9):  # the 2nd ... 10th: only the 10th warns, with the count
            prepare_point_cloud(xyz, rgb, 100)
    assert [r.getMessage().count("(10 such clouds") for r in caplog.records] == [1]


def test_no_valid_point_names_the_filter():
    xyz, rgb = _cloud(50)
    with pytest.raises(ValueError, match="after workspace crop: 0"):
        prepare_point_cloud(xyz, rgb, 16, workspace_min=(5, 5, 5), workspace_max=(6, 6, 6))


def test_bad_arguments():
    xyz, rgb = _cloud(50)
    with pytest.raises(ValueError, match="last dimension of 3"):
        prepare_point_cloud(np.zeros((10, 4)), None, 8)
    with pytest.raises(ValueError, match="`rgb` has 10 rows"):
        prepare_point_cloud(xyz, rgb[:10], 8)
    with pytest.raises(ValueError, match="needs `segmentation`"):
        prepare_point_cloud(xyz, rgb, 8, keep_segmentation_ids=[1])
    with pytest.raises(ValueError, match="give both"):
        prepare_point_cloud(xyz, rgb, 8, workspace_min=(0, 0, 0))
    with pytest.raises(ValueError, match="num_points=0 must be >= 1"):
        prepare_point_cloud(xyz, rgb, 0)
    with pytest.raises(ValueError, match=r"float `rgb` must lie in \[0, 1\].*uint8"):
        prepare_point_cloud(xyz, np.full((50, 3), 200.0), 8)


def test_deterministic():
    xyz, rgb = _cloud(1000)
    np.testing.assert_array_equal(prepare_point_cloud(xyz, rgb, 64), prepare_point_cloud(xyz, rgb, 64))


def test_segment_quota_keeps_a_small_object_resolved():
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.5, 0.5, 5000), rng.uniform(-0.5, 0.5, 5000), np.zeros(5000)])
    cube = rng.uniform(-0.02, 0.02, (80, 3)) + [0.1, 0.1, 0.02]
    xyz = np.concatenate([table, cube])
    seg = np.concatenate([np.zeros(5000, int), np.full(80, 18)])
    plain = prepare_point_cloud(xyz, None, 128, segmentation=seg)
    quota = prepare_point_cloud(xyz, None, 128, segmentation=seg, segment_quota={18: 40})
    near = lambda pc: int((np.abs(pc[:, :3] - [0.1, 0.1, 0.02]).max(1) <= 0.0201).sum())
    assert near(quota) >= 40 > near(plain)
    assert quota.shape == (128, 6) and len(np.unique(quota[:, :3], axis=0)) == 128  # no duplicates
