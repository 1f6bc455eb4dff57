"""The AffordDP baseline (`--policy.conditioning=afforddp`): demo motions in the memory, the anchor step's
one-shot transferred replay (fixed whatever the object does), the contact held at its first-frame position,
and a real `lerobot-train` -> `lerobot-eval` run."""

import json

import numpy as np
import pytest
import torch

from lerobot_affordtraj.affordance.memory import AffordanceMemory, load_memory
from lerobot_affordtraj.constants import (
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_POSE,
)
from lerobot_affordtraj.geometry.se3 import pose_apply, pose_compose, pose_inverse
from lerobot_affordtraj.synthetic import SEG_BOX

from .helpers import REPO_ID, make_step, run_cli, run_step, scene_observation


def test_memory_holds_each_demos_motion_relative_to_its_first_pose(memory_file, camera_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    camera_dataset = LeRobotDataset(camera_dataset.repo_id, root=camera_dataset.root)
    memory = load_memory(memory_file)
    for e in range(len(memory)):
        ep = camera_dataset.meta.episodes[e]
        a, b = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
        poses = torch.stack([camera_dataset[i][OBS_OBJECT_POSE] for i in range(a, b)])
        assert int(memory.motion_length[e]) == b - a
        expected = pose_compose(pose_inverse(poses[:1]).expand_as(poses), poses)
        torch.testing.assert_close(memory.relative_motion(e), expected, atol=1e-5, rtol=0)


def replay_step(memory_file):
    return make_step(
        memory_file,
        mode="privileged",
        produce_target_pose=False,
        produce_initial_pose=True,
        produce_replay=True,
        replay_horizon=4,
    )


def test_replay_is_the_retrieved_demo_transferred_once_and_held_fixed(memory_file):
    step = replay_step(memory_file)
    memory = step.memory
    _, obs = scene_observation(11, t=0)
    first = run_step(step, obs)
    anchor = step.anchors[0]
    t0 = obs[OBS_OBJECT_POSE][0]
    motion = memory.relative_motion(anchor.entry)
    c_obj = torch.as_tensor(anchor.contact_in_object, dtype=torch.float32)
    expected = pose_apply(pose_compose(t0.expand(4, 7), motion[1:5]), c_obj)
    torch.testing.assert_close(first[OBS_AFFORDANCE_TRAJECTORY][0], expected, atol=1e-5, rtol=0)
    torch.testing.assert_close(first[OBS_INITIAL_OBJECT_POSE][0], t0)
    # Three steps later, with the object somewhere else entirely: the replay only advances in time.
    _, later = scene_observation(11, t=3)
    later[OBS_OBJECT_POSE] = later[OBS_OBJECT_POSE] + torch.tensor([[0.05, -0.03, 0, 0, 0, 0, 0]])
    out = run_step(step, later)
    steps = torch.clamp(torch.arange(4, 8), max=len(motion) - 1)
    expected = pose_apply(pose_compose(t0.expand(4, 7), motion[steps]), c_obj)
    torch.testing.assert_close(out[OBS_AFFORDANCE_TRAJECTORY][0], expected, atol=1e-5, rtol=0)
    torch.testing.assert_close(out[OBS_INITIAL_OBJECT_POSE][0], t0)
    # The contact point still follows the tracked object (the model holds it at T_0 itself).
    torch.testing.assert_close(out[OBS_CONTACT_POINT][0], pose_apply(later[OBS_OBJECT_POSE][0], c_obj))


def test_replay_without_demo_motions_is_refused(memory_file):
    step = replay_step(memory_file)
    state = {k: v for k, v in step.memory.state_dict().items() if not k.startswith("motion")}
    step.set_memory(AffordanceMemory.from_state_dict(step.memory.tasks, step.memory.encoder, state))
    _, obs = scene_observation(3)
    with pytest.raises(ValueError, match="holds no demo motion.*--motion_dataset"):
        run_step(step, obs)


def test_the_model_holds_the_contact_at_its_first_frame_position(synthetic_dataset):
    from .helpers import make_tiny_policy

    policy, _, _ = make_tiny_policy(synthetic_dataset, conditioning="afforddp")
    t0 = torch.tensor([[0.1, 0.0, 0.02, 1, 0, 0, 0]])
    q = torch.tensor([np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)], dtype=torch.float32)
    tt = torch.cat([torch.tensor([0.15, 0.02, 0.02]), q])[None]
    c_obj = torch.tensor([0.05, 0.0, 0.0])
    batch = {
        OBS_INITIAL_OBJECT_POSE: t0[:, None].expand(1, 2, 7),
        OBS_OBJECT_POSE: torch.stack([t0, tt], dim=1),
        OBS_CONTACT_POINT: torch.stack([pose_apply(t0, c_obj), pose_apply(tt, c_obj)], dim=1),
    }
    held = policy.model.static_point(batch)
    torch.testing.assert_close(held, pose_apply(t0, c_obj)[:, None].expand(1, 2, 3), atol=1e-6, rtol=0)


@pytest.mark.slow
def test_afforddp_trains_and_evaluates_through_the_real_clis(synthetic_dataset, memory_file, tmp_path):
    out = tmp_path / "train"
    run_cli(
        "lerobot-train",
        [
            "--policy.type=affordtraj",
            "--policy.preset=small",
            "--policy.conditioning=afforddp",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={synthetic_dataset.root}",
            f"--policy.affordance_memory_path={memory_file}",
            "--policy.anchor_camera=top",
            f"--policy.anchor_target_segmentation_ids=[{SEG_BOX}]",
            "--policy.anchor_mode=privileged",
            "--steps=10",
            "--batch_size=4",
            "--num_workers=0",
            f"--output_dir={out}",
        ],
        tmp_path,
    )
    ckpt = out / "checkpoints" / "000010" / "pretrained_model"
    assert json.loads((ckpt / "config.json").read_text())["conditioning"] == "afforddp"
    run_cli(
        "lerobot-eval",
        [
            f"--policy.path={ckpt}",
            "--env.type=affordtraj_synthetic",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--seed=10000",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        tmp_path,
    )
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert len(info["per_task"][0]["metrics"]["successes"]) == 1
