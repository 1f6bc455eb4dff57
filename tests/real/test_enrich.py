"""`affordtraj-enrich` on a recording in `lerobot-record`'s format (ray-cast scene, so the truth is known),
and the rollout preprocessor step reproducing the enrichment's processing from the same frames."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from lerobot_affordtraj.constants import (
    OBS_CONTACT_POINT,
    OBS_OBJECT_POSE,
    OBS_POINTCLOUD,
    OBS_STATE,
    CameraKeys,
)
from lerobot_affordtraj.synthetic import WORKSPACE_MAX, WORKSPACE_MIN

from .recorded import CAMERA, OBS_NAMES, make_recorded_dataset

pytest.importorskip("open3d")


def settings(prompt="largest"):
    from lerobot_affordtraj.perception.rgbd_perception import PerceptionSettings

    return PerceptionSettings(
        camera=CAMERA, prompt=prompt, num_points=256, workspace_min=WORKSPACE_MIN, workspace_max=WORKSPACE_MAX
    )


@pytest.fixture(scope="module")
def enriched(tmp_path_factory):
    from lerobot_affordtraj.real.enrich import enrich_dataset

    tmp = tmp_path_factory.mktemp("enrich")
    scenes = make_recorded_dataset(tmp / "rec", episodes=2, steps=16)
    report = enrich_dataset("local/recorded", tmp / "rec", tmp / "aff", settings())
    return tmp, scenes, report


def test_enriched_dataset_labels_match_the_scene(enriched):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.geometry.se3 import pose_apply, pose_compose, pose_inverse

    tmp, scenes, report = enriched
    assert report.written == 2 and report.skipped == {} and report.frames == 32
    ds = LeRobotDataset("local/recorded_affordtraj", root=tmp / "aff")
    # the state is exactly what lerobot-rollout hands the policy: the recorded `.pos` features, in order
    assert ds.meta.features[OBS_STATE]["names"] == OBS_NAMES
    floats = [k for k, f in ds.meta.features.items() if f["dtype"] == "float32"]
    assert all(k in ds.meta.stats for k in floats)
    first = {}
    for i in range(len(ds)):
        item = ds[i]
        ep, t = int(item["episode_index"]), int(item["frame_index"])
        scene = scenes[ep]
        pose = item[OBS_OBJECT_POSE].double()
        first.setdefault(ep, pose)
        # tracked motion since frame 0 carries the box centre to its true position (object frame = first
        # cloud's centroid, so compare motions, not poses); measured max 6 mm on this planar top view
        motion = pose_compose(pose, pose_inverse(first[ep]))
        centre = pose_apply(motion, torch.tensor(scene.centre(0))).numpy()
        assert np.linalg.norm(centre - scene.centre(t)) < 0.010, (ep, t)
        # contact label: the TCP where the gripper closed (within one 2 cm step of the true contact point),
        # carried with the tracked box; measured <= 3.7 mm
        assert np.linalg.norm(item[OBS_CONTACT_POINT].numpy() - scene.contact(t)) < 0.02, (ep, t)
        cloud = item[OBS_POINTCLOUD].numpy()
        assert cloud.shape == (256, 6) and np.all(cloud[:, :3] >= np.array(WORKSPACE_MIN) - 1e-6)
    meta = json.loads((tmp / "aff" / "meta" / "affordtraj_enrich.json").read_text())
    assert meta["perception"]["camera_record"]["serial_number"] == "synthetic"
    memory = LeRobotDataset("local/recorded_affordtraj_memory", root=tmp / "aff_memory")
    keys = CameraKeys(CAMERA)
    assert memory.meta.total_episodes == 2 and memory[0][keys.segmentation].max() == 1
    # depth kept as LeRobot stores depth (mm depth map), the recorded first frame's depth to the millimetre
    assert memory.meta.features[keys.image_depth]["info"]["depth_unit"] == "mm"
    recorded = LeRobotDataset("local/recorded", root=tmp / "rec")
    np.testing.assert_allclose(
        memory[0][keys.image_depth].numpy(), recorded[0][keys.image_depth].numpy(), atol=1.0
    )


def test_rollout_step_reproduces_the_enrichment(enriched):
    """The saved `affordtraj_rgbd_perception` step, fed a frame as lerobot-rollout builds it (uint8 HWC
    colour, uint16 mm depth through `prepare_observation_for_inference`), gives the enrichment's cloud and
    pose."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.utils import prepare_observation_for_inference
    from lerobot.processor import DataProcessorPipeline

    from lerobot_affordtraj.processors.rgbd_perception_step import (
        AffordTrajRgbdPerceptionStep,
        load_perception_settings,
    )

    tmp, _, _ = enriched
    step = AffordTrajRgbdPerceptionStep(settings=load_perception_settings(tmp / "aff"))
    pipe = DataProcessorPipeline(steps=[step], name="t")
    pipe.save_pretrained(tmp / "pipe")
    loaded = DataProcessorPipeline.from_pretrained(tmp / "pipe", config_filename="t.json")
    rec = LeRobotDataset("local/recorded", root=tmp / "rec")
    aff = LeRobotDataset("local/recorded_affordtraj", root=tmp / "aff")
    keys = CameraKeys(CAMERA)
    for episode_start in (0, 16):  # two episodes: reset() between them, as lerobot-rollout does
        loaded.reset()
        for i in range(episode_start, episode_start + 3):
            item = rec[i]
            frame = {
                OBS_STATE: item[OBS_STATE].numpy(),
                keys.image: np.round(item[keys.image].permute(1, 2, 0).numpy() * 255).astype(np.uint8),
                f"{keys.image}_depth": item[f"{keys.image}_depth"].permute(1, 2, 0).numpy().astype(np.uint16),
            }
            size = frame[keys.image].shape[:2]
            obs = prepare_observation_for_inference(dict(frame), torch.device("cpu"), "t", "affordtraj_ur7e")
            out = loaded.process_observation(obs)
            want = aff[i]
            assert torch.allclose(out[OBS_OBJECT_POSE][0], want[OBS_OBJECT_POSE], atol=1e-4)
            assert torch.allclose(out[OBS_POINTCLOUD][0], want[OBS_POINTCLOUD], atol=1e-4)
            assert out[keys.mask].shape == out[keys.depth].shape == (1, *size)


def test_enrich_errors_name_the_fix(enriched, tmp_path):
    from lerobot_affordtraj.real.enrich import enrich_dataset

    tmp, _, _ = enriched
    with pytest.raises(FileExistsError, match="never writes into an existing directory"):
        enrich_dataset("local/recorded", tmp / "rec", tmp / "aff", settings())
    with pytest.raises(RuntimeError, match="every episode was skipped.*object lost at frame 0"):
        enrich_dataset("local/recorded", tmp / "rec", tmp_path / "green", settings("green"))
    with pytest.raises(ValueError, match="no 'observation.images.side'"):
        enrich_dataset("local/recorded", tmp / "rec", tmp_path / "side", replace(settings(), camera="side"))


def test_perception_settings_file_errors_name_the_file(tmp_path):
    """--policy.rgbd_perception_path naming a missing, malformed or foreign JSON: the error names it."""
    from lerobot_affordtraj.processors.rgbd_perception_step import load_perception_settings

    with pytest.raises(FileNotFoundError, match="affordtraj_enrich.json that affordtraj-enrich wrote"):
        load_perception_settings(tmp_path / "nowhere.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=f"{bad}: malformed JSON"):
        load_perception_settings(bad)
    foreign = tmp_path / "foreign.json"
    for content in ({"perception": {"camera": "front", "prompt": "cube", "fov": 60}}, {"report": {}}):
        foreign.write_text(json.dumps(content))
        with pytest.raises(ValueError, match=f"{foreign}: its `perception` block is not the settings"):
            load_perception_settings(foreign)
