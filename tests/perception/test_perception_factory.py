"""Backend factories, registered configuration types and their validation; the package stays light."""

import subprocess
import sys
from dataclasses import dataclass, field

import draccus
import pytest

from lerobot_affordtraj.perception import (
    IcpPoseTrackerConfig,
    PoseTrackerConfig,
    SegmenterConfig,
    TabletopSegmenterConfig,
    make_segmenter,
    make_tracker,
)
from lerobot_affordtraj.perception.segmentation import TabletopSegmenter
from lerobot_affordtraj.perception.tracking import IcpPoseTracker

from ..helpers import PROBE_TIMEOUT_S


def test_registered_types():
    assert set(SegmenterConfig.get_known_choices()) == {"tabletop", "grounding_dino_sam"}
    assert set(PoseTrackerConfig.get_known_choices()) == {"icp", "foundationpose"}
    assert TabletopSegmenterConfig().type == "tabletop" and IcpPoseTrackerConfig().type == "icp"


def test_factories_build_by_name_or_config():
    segmenter = make_segmenter("tabletop", min_height_m=0.02)
    assert isinstance(segmenter, TabletopSegmenter) and segmenter.config.min_height_m == 0.02
    config = TabletopSegmenterConfig(cluster_voxel_m=0.02)
    assert make_segmenter(config).config is config
    assert make_segmenter(config, seed=3).config.seed == 3 and config.seed == 0  # overrides copy the config
    tracker = make_tracker(IcpPoseTrackerConfig(voxel_size_m=0.003))
    assert isinstance(tracker, IcpPoseTracker) and tracker.config.correspondence_m == pytest.approx(0.009)


@dataclass
class _Command:
    segmenter: SegmenterConfig = field(default_factory=TabletopSegmenterConfig)
    tracker: PoseTrackerConfig = field(default_factory=IcpPoseTrackerConfig)


def test_configs_parse_from_a_command_line():
    cmd = draccus.parse(
        _Command,
        args=[
            "--segmenter.type=grounding_dino_sam",
            "--segmenter.model_dir=/weights",
            "--segmenter.box_threshold=0.3",
            "--tracker.type=icp",
            "--tracker.voxel_size_m=0.003",
            "--tracker.coarse_scale=null",
        ],
    )
    assert cmd.segmenter.type == "grounding_dino_sam" and cmd.segmenter.box_threshold == 0.3
    assert str(cmd.segmenter.resolved_sam_dir) == "/weights/sam"
    assert cmd.tracker.voxel_size_m == 0.003 and cmd.tracker.coarse_scale is None
    cmd = draccus.parse(
        _Command, args=["--segmenter.workspace_min=[-0.3,-0.3,0]", "--segmenter.workspace_max=[0.3,0.3,0.4]"]
    )
    assert cmd.segmenter.type == "tabletop" and cmd.segmenter.workspace_max == (0.3, 0.3, 0.4)


def test_factory_errors_list_what_exists():
    with pytest.raises(ValueError, match=r"Unknown segmenter 'sam2'.*\['grounding_dino_sam', 'tabletop'\]"):
        make_segmenter("sam2")
    with pytest.raises(ValueError, match=r"Unknown tracker 'teaser'.*\['foundationpose', 'icp'\]"):
        make_tracker("teaser")
    with pytest.raises(ValueError, match=r"no option\(s\) \['voxel'\].*voxel_size_m"):
        make_tracker("icp", voxel=0.01)
    with pytest.raises(ValueError, match="Unknown segmenter"):
        make_segmenter(IcpPoseTrackerConfig())


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (TabletopSegmenterConfig, {"min_mask_pixels": 0}, "min_mask_pixels"),
        (TabletopSegmenterConfig, {"border_margin_px": -1}, "border_margin_px"),
        (TabletopSegmenterConfig, {"workspace_min": (0, 0, 0)}, "both workspace_min and workspace_max"),
        (
            TabletopSegmenterConfig,
            {"workspace_min": (0, 0, 0), "workspace_max": (1, -1, 1)},
            "below workspace_max",
        ),
        (TabletopSegmenterConfig, {"table_plane": (0, 0, 0, 1)}, "non-zero normal"),
        (TabletopSegmenterConfig, {"table_normal": (0, 1)}, "table_normal must be 3"),
        (TabletopSegmenterConfig, {"min_height_m": 0.2, "max_height_m": 0.1}, "must exceed min_height_m"),
        (TabletopSegmenterConfig, {"cluster_voxel_m": 0}, "cluster_voxel_m must be a positive"),
        (TabletopSegmenterConfig, {"min_color_fraction": 1.5}, "min_color_fraction"),
        (IcpPoseTrackerConfig, {"voxel_size_m": -1.0}, "voxel_size_m"),
        (IcpPoseTrackerConfig, {"coarse_scale": 0.5}, "coarse_scale"),
        (IcpPoseTrackerConfig, {"min_points": 2}, "min_points"),
    ],
)
def test_config_validation(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


def test_importing_the_package_loads_no_backend():
    code = (
        "import sys, lerobot_affordtraj.perception\n"
        "heavy = [m for m in ('open3d', 'cv2', 'lerobot_affordtraj.perception.segmentation',"
        " 'lerobot_affordtraj.perception.tracking') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=PROBE_TIMEOUT_S)
