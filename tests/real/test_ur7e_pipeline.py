"""The real-arm data path end to end for the UR7e follower: LeRobot's own `record()` (scripted teleoperator) →
`affordtraj-enrich` → `affordtraj-build-memory` → `lerobot-train --policy.type=affordtraj` → LeRobot's own
`rollout()` (episodic, 2 episodes, processors reset between them).

`record()` and `rollout()` run in this process because `RTDEControlInterface` cannot be faked on a socket: it
is an autospec where the follower's driver creates it; the arm's state comes from the real
`RTDEReceiveInterface` reading a fake controller process, the gripper is a fake Robotiq server, the camera
plays a synthetic D455 recording (`ur7e_rig.py`). The other three steps run as the installed CLIs.
"""

import json
import logging

import pytest

from ..helpers import run_cli
from .a1_scene import WORKSPACE_MAX, WORKSPACE_MIN, write_scene_recording
from .ur7e_rig import (
    FPS,
    UR7eRig,
    assert_nothing_left_behind,
    assert_only_clamped_targets,
    assert_stopped_on_disconnect,
    in_process,
    record_config,
    rollout_config,
    servo_targets,
    teleop_file,
)

pytest.importorskip("rtde_receive")
pytest.importorskip("pyrealsense2")
pytest.importorskip("open3d")

pytestmark = pytest.mark.slow


def test_record_enrich_train_rollout(tmp_path, caplog):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.scripts.lerobot_record import record
    from lerobot.scripts.lerobot_rollout import rollout

    bag, calib = write_scene_recording(tmp_path, num_frames=60)
    teleop = teleop_file(tmp_path / "teleop.json")
    rec, aff = tmp_path / "rec", tmp_path / "aff"

    with UR7eRig() as rig:
        # --- record: 2 episodes of 1 s at 10 fps, scripted teleoperator
        with in_process():
            dataset = record(record_config(rig, bag, calib, rec, teleop))
        assert dataset.meta.total_episodes == 2
        cameras = json.loads((rec / "meta" / "affordtraj_cameras.json").read_text())
        assert cameras["robot_type"] == "affordtraj_ur7e"
        assert cameras["cameras"]["front"]["depth_unit"] == "mm"
        assert cameras["cameras"]["front"]["extrinsics_source"] == str(calib)
        loaded = LeRobotDataset("local/ur7e_rec", root=rec)
        assert loaded.meta.total_episodes == 2 and "observation.images.front_depth" in loaded.meta.features
        # The control path: the driver built one control interface at 1 / servo period, streamed servoJ with
        # that period and only clamped targets (the teleoperator asks for the elbow beyond its limit and for
        # base steps above the cap), and stopped the arm on disconnect.
        (record_control,) = rig.controls
        assert rig.control_class.call_args.args[:2] == (rig.rtde.host, float(FPS))
        assert_only_clamped_targets(record_control)
        wanted = loaded.hf_dataset["action"]
        assert max(float(a[0]) for a in wanted) - servo_targets(record_control)[:, 0].max() > 0.05
        assert_stopped_on_disconnect(record_control)

        # --- enrich, memory, train: the installed CLIs
        run_cli(
            "affordtraj-enrich",
            [
                "--dataset.repo_id=local/ur7e_rec",
                f"--dataset.root={rec}",
                f"--output_root={aff}",
                "--camera=front",
                "--prompt=red cube",
                "--segmenter={type: tabletop, table_normal: [0, 0, 1], min_mask_pixels: 40}",
                f"--workspace_min={list(WORKSPACE_MIN)}",
                f"--workspace_max={list(WORKSPACE_MAX)}",
                "--num_points=256",
            ],
            tmp_path,
        )
        assert json.loads((aff / "meta" / "info.json").read_text())["total_episodes"] == 2
        run_cli(
            "affordtraj-build-memory",
            [
                "--dataset.repo_id=local/ur7e_rec_affordtraj_memory",
                f"--dataset.root={aff}_memory",
                "--camera=front",
                "--target_segmentation_ids=[1]",
                f"--output={tmp_path / 'memory.safetensors'}",
            ],
            tmp_path,
        )
        run_cli(
            "lerobot-train",
            [
                "--policy.type=affordtraj",
                "--policy.preset=small",
                "--policy.device=cpu",
                "--dataset.repo_id=local/ur7e_rec_affordtraj",
                f"--dataset.root={aff}",
                "--steps=2",
                "--batch_size=4",
                f"--output_dir={tmp_path / 'train'}",
                "--num_workers=0",
                "--save_freq=2",
                "--log_freq=1",
                f"--policy.affordance_memory_path={tmp_path / 'memory.safetensors'}",
                "--policy.anchor_camera=front",
                f"--policy.rgbd_perception_path={aff}",
                # few DDIM steps: the rollout's 1 s episodes then see several control steps on a CPU
                "--policy.num_inference_steps=2",
                "--policy.pose_num_inference_steps=4",
            ],
            tmp_path,
        )
        ckpt = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
        steps = [
            s["registry_name"] for s in json.loads((ckpt / "policy_preprocessor.json").read_text())["steps"]
        ]
        assert steps.index("affordtraj_rgbd_perception") < steps.index("affordtraj_anchor")

        # --- rollout: 2 episodes, per-episode processor state
        caplog.set_level(logging.INFO)
        caplog.set_level(
            logging.DEBUG, logger="lerobot_affordtraj.processors.anchor_step"
        )  # each anchor: DEBUG
        with in_process():
            rollout(rollout_config(rig, bag, calib, ckpt, tmp_path / "rollout"))
        log = caplog.text
        starts = [r for r in caplog.records if "affordtraj anchor: episode start" in r.getMessage()]
        assert len(starts) == 2, log[-4000:]  # a new anchor (and a new tracked object) each episode
        assert "Could not return to initial position" not in log
        assert "Rollout finished" in log
        assert LeRobotDataset("local/rollout_ur7e", root=tmp_path / "rollout").meta.total_episodes == 2
        (rollout_control,) = rig.controls[1:]
        assert rollout_control.servoJ.call_count > 2
        assert_only_clamped_targets(rollout_control)
        assert_stopped_on_disconnect(rollout_control)
    assert_nothing_left_behind()
