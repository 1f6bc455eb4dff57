"""ManiSkill3 demos -> LeRobotDataset: what is written, that it loads with stats, labels are consistent,
and that conversion and evaluation produce the same processed observation (one function)."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("mani_skill")

from lerobot_affordtraj.constants import (
    ACTION,
    OBS_CONTACT_POINT,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_TARGET_POSE,
)


@pytest.fixture(scope="module")
def pushcube(tmp_path_factory):
    from lerobot_affordtraj.sim.maniskill.demos import generate_demos

    root = tmp_path_factory.mktemp("ms") / "pushcube"
    report = generate_demos("PushCube-v1", root, num_demos=2, seed=0)
    return root, report


def test_two_episode_pushcube_dataset_loads_with_stats(pushcube):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, report = pushcube
    assert report.succeeded == 2 and report.seeds == [0, 1], report
    ds = LeRobotDataset("local/pushcube", root=root)
    assert ds.meta.total_episodes == 2 and ds.fps == 20 and ds.meta.robot_type == "maniskill_panda"
    floats = [k for k, f in ds.meta.features.items() if f["dtype"] == "float32"]
    assert {OBS_POINTCLOUD, OBS_STATE, OBS_CONTACT_POINT, OBS_TARGET_POSE, ACTION} <= set(floats)
    for key in floats:
        assert key in ds.meta.stats and {"min", "max", "mean", "std"} <= set(ds.meta.stats[key]), key
    assert ds[0][OBS_POINTCLOUD].shape == (512, 6)
    meta = json.loads((root / "meta" / "affordtraj_demos.json").read_text())
    assert meta["demo_seeds"] == [0, 1] and meta["camera"] == "base_camera"


def test_contact_label_is_one_object_fixed_point(pushcube):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.geometry.se3 import pose_apply, pose_inverse

    ds = LeRobotDataset("local/pushcube", root=pushcube[0])
    ep = ds.meta.episodes[0]
    items = [ds[i] for i in range(int(ep["dataset_from_index"]), int(ep["dataset_to_index"]))]
    local = torch.stack(
        [pose_apply(pose_inverse(it[OBS_OBJECT_POSE]), it[OBS_CONTACT_POINT]) for it in items]
    )
    assert (local - local[0]).abs().max() < 1e-4
    # On the 4 cm cube's surface (one coordinate at the half-size), the face the TCP pushes (-x).
    assert abs(local[0].abs().max().item() - 0.02) < 1e-4 and local[0][0] < -0.0199, local[0]
    # The future-pose label is the next frames' pose.
    torch.testing.assert_close(items[3][OBS_OBJECT_POSE_TRAJECTORY][0], items[4][OBS_OBJECT_POSE])


def test_conversion_and_eval_see_the_same_observation(pushcube):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv

    ds = LeRobotDataset("local/pushcube", root=pushcube[0])
    env = ManiSkillEnv("PushCube-v1")
    frame, _ = env.reset(seed=1)  # the second demo's seed
    env.close()
    item = ds[int(ds.meta.episodes[1]["dataset_from_index"])]
    np.testing.assert_allclose(item[OBS_POINTCLOUD].numpy(), frame["pointcloud"], atol=1e-6)
    np.testing.assert_allclose(item[OBS_STATE].numpy(), frame["agent_pos"], atol=1e-6)
    np.testing.assert_allclose(item[OBS_OBJECT_POSE].numpy(), frame["object_pose"], atol=1e-6)


def test_memory_dataset_builds_a_memory(pushcube):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.affordance.image_encoders import ColorShapeEncoder
    from lerobot_affordtraj.cli.build_memory import build_memory_from_dataset

    root = pushcube[0]
    meta = json.loads((root / "meta" / "affordtraj_demos.json").read_text())
    data = LeRobotDataset("local/pushcube_memory", root=f"{root}_memory")
    memory = build_memory_from_dataset(
        data, meta["camera"], [meta["source_segmentation_id"]], ColorShapeEncoder()
    )
    assert len(memory) == 2 and memory.crop.shape[1:] == (128, 128, 3)
    # Depth as LeRobot stores it: a depth-map feature in millimetres, equal to the env's metric depth.
    from lerobot_affordtraj.constants import CameraKeys
    from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv

    keys = CameraKeys(meta["camera"])
    feature = data.meta.features[keys.image_depth]
    assert (
        feature["info"]["is_depth_map"]
        and feature["info"]["depth_unit"] == "mm"
        and keys.depth not in data.meta.features
    )
    env = ManiSkillEnv("PushCube-v1", perception=True)
    frame, _ = env.reset(seed=0)
    env.close()
    stored = data[0][keys.image_depth].reshape(frame[f"{meta['camera']}_depth"].shape).numpy()
    np.testing.assert_allclose(stored / 1000.0, frame[f"{meta['camera']}_depth"], atol=6e-4)


def test_refuses_to_overwrite_and_unknown_tasks(pushcube):
    from lerobot_affordtraj.sim.maniskill.demos import generate_demos

    with pytest.raises(FileExistsError, match="never writes into an existing directory"):
        generate_demos("PushCube-v1", pushcube[0], num_demos=1)
    with pytest.raises(ValueError, match="Unknown ManiSkill task 'PullCube-v1'"):
        generate_demos("PullCube-v1", pushcube[0].parent / "pull", num_demos=1)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        generate_demos("StackCube-v1", pushcube[0].parent / "stack", num_demos=1, seed=-1)


@pytest.mark.parametrize("suffix", ["", "_memory"])
def test_lerobot_dataset_viz_opens_our_datasets(pushcube, tmp_path, suffix):
    """LeRobot's own viewer (the `viz` extra: rerun) on the demos and on the RGB-D memory dataset, in rerun's
    save mode (an .rrd file instead of a viewer window)."""
    pytest.importorskip("rerun", reason="the viz extra (rerun-sdk) is not installed")
    from ..helpers import run_cli

    root = Path(f"{pushcube[0]}{suffix}")
    out = tmp_path / "rrd"
    run_cli(
        "lerobot-dataset-viz",
        [
            f"--repo-id=local/pushcube{suffix}",
            f"--root={root}",
            "--episode-index=0",
            "--mode=local",
            "--save=1",
            f"--output-dir={out}",
            "--num-workers=0",
        ],
        tmp_path,
    )
    (rrd,) = out.glob("*.rrd")
    payload = rrd.read_bytes()
    if not suffix:
        assert b"/state" in payload and b"/action" in payload
    else:
        assert b"observation.images.base_camera_depth:DepthImage" in payload  # depth shown as depth


def test_privileged_state_is_the_same_in_the_demos_and_the_env(tmp_path):
    """`--privileged_state`: the demos' `observation.environment_state` is the object's pose then the
    target's, the env emits the same at the same seed, and `--env.privileged_state` declares it for
    `lerobot-eval`."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.envs.utils import env_to_policy_features, preprocess_observation

    from lerobot_affordtraj.constants import OBS_ENV_STATE
    from lerobot_affordtraj.sim.maniskill.config import ManiSkillEnvConfig
    from lerobot_affordtraj.sim.maniskill.demos import generate_demos
    from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv

    root = tmp_path / "pick"
    generate_demos("PickCube-v1", root, num_demos=1, seed=0, privileged_state=True)
    item = LeRobotDataset("local/pickcube", root=root)[0]
    expected = torch.cat([item[OBS_OBJECT_POSE], item[OBS_TARGET_POSE]])
    torch.testing.assert_close(item[OBS_ENV_STATE], expected)
    env = ManiSkillEnv("PickCube-v1", privileged_state=True)
    try:
        frame, _ = env.reset(seed=0)
        assert env.observation_space["environment_state"].shape == (14,)
    finally:
        env.close()
    np.testing.assert_allclose(frame["environment_state"], item[OBS_ENV_STATE].numpy(), atol=1e-6)
    assert preprocess_observation({"environment_state": frame["environment_state"][None]})[
        OBS_ENV_STATE
    ].shape == (
        1,
        14,
    )
    features = env_to_policy_features(ManiSkillEnvConfig(task="PickCube-v1", privileged_state=True))
    assert features[OBS_ENV_STATE].shape == (14,)
    assert OBS_ENV_STATE not in env_to_policy_features(ManiSkillEnvConfig(task="PickCube-v1"))
