"""The real-arm data path end to end with the real LeRobot CLIs, the A1 follower on a fake A1 Runtime (its
own process, the protocol's real gRPC servicer) and the RealSense camera type playing a synthetic D455
recording: `lerobot-record` (scripted teleoperator) → `affordtraj-enrich` → `affordtraj-build-memory` →
`lerobot-train --policy.type=affordtraj` → `lerobot-rollout` (2 episodes, processors reset between them)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ..helpers import run_cli
from .a1_scene import WORKSPACE_MAX, WORKSPACE_MIN, write_scene_recording

pytest.importorskip("grpc")
pytest.importorskip("pyrealsense2")
pytest.importorskip("open3d")

pytestmark = pytest.mark.slow
FAKE_RUNTIME = Path(__file__).parents[1] / "robots" / "a1" / "fake_runtime.py"
TASK = "pick up the red cube"
TCP = "[tcp_x_mm,tcp_y_mm,tcp_z_mm,tcp_qw,tcp_qx,tcp_qy,tcp_qz]"


class FakeRuntimeProcess:
    def __init__(self, socket_path: Path):
        self.proc = subprocess.Popen(
            [sys.executable, str(FAKE_RUNTIME), "--socket", str(socket_path), "--report-tcp"],
            stdout=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline()
        assert "ready" in line, line
        self.endpoint = f"unix://{socket_path}"

    def stop(self):
        self.proc.terminate()
        self.proc.wait(10)


def robot_args(endpoint: str, bag: Path, calib: Path) -> list[str]:
    cams = (
        f"{{front: {{type: affordtraj_realsense, playback_path: {bag}, calibration_path: {calib}, "
        "width: 160, height: 120, fps: 10}}"
    )
    return [
        "--robot.type=affordtraj_a1",
        f"--robot.endpoint={endpoint}",
        f"--robot.cameras={cams}",
        f"--robot.tcp_pose_names={TCP}",
    ]


def episodes(root: Path) -> int:
    return json.loads((root / "meta" / "info.json").read_text())["total_episodes"]


def test_record_enrich_train_rollout(tmp_path):
    short = Path(__import__("tempfile").mkdtemp(dir="/tmp", prefix="a1"))  # unix socket paths must be short
    # Playback is frame-stepped and never repeats: each camera read takes the next frameset, so a fast machine
    # reads more of them. The rollout alone reads up to 2 episodes x 4 s x 10 fps = 80 (plus the return to the
    # start pose); 200 leaves a margin whatever the machine's speed.
    bag, calib = write_scene_recording(tmp_path, num_frames=200)
    names = [f"joint_{i}.pos" for i in range(1, 7)] + ["gripper.pos"]
    rows = [[0.0, 0.5 + 0.01 * k, -0.5, 0.0, 0.3, 0.0, 1.0 if k >= 4 else 0.0] for k in range(30)]
    (tmp_path / "teleop.json").write_text(json.dumps({"names": names, "actions": rows}))
    rec, aff = tmp_path / "rec", tmp_path / "aff"
    dataset_args = [
        "--dataset.single_task=" + TASK,
        "--dataset.fps=10",
        "--dataset.reset_time_s=0",
        "--dataset.num_episodes=2",
        "--dataset.push_to_hub=false",
        "--display_data=false",
        "--play_sounds=false",
    ]

    runtime = FakeRuntimeProcess(short / "rec.sock")
    try:
        run_cli(
            "lerobot-record",
            [
                *robot_args(runtime.endpoint, bag, calib),
                f"--robot.camera_records_root={rec}",
                "--teleop.type=affordtraj_scripted",
                f"--teleop.trajectory_path={tmp_path / 'teleop.json'}",
                "--dataset.repo_id=local/a1_rec",
                f"--dataset.root={rec}",
                "--dataset.episode_time_s=1",
                *dataset_args,
            ],
            tmp_path,
            extra_env={"AFFORDTRAJ_LOG_LEVEL": "DEBUG"},  # each episode's anchor is logged at DEBUG
        )
    finally:
        runtime.stop()
    assert episodes(rec) == 2
    cameras = json.loads((rec / "meta" / "affordtraj_cameras.json").read_text())["cameras"]
    assert cameras["front"]["depth_unit"] == "mm" and cameras["front"]["extrinsics_source"] == str(calib)

    run_cli(
        "affordtraj-enrich",
        [
            "--dataset.repo_id=local/a1_rec",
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
    assert episodes(aff) == 2
    run_cli(
        "affordtraj-build-memory",
        [
            "--dataset.repo_id=local/a1_rec_affordtraj_memory",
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
            "--dataset.repo_id=local/a1_rec_affordtraj",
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
        ],
        tmp_path,
    )
    ckpt = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    steps = [s["registry_name"] for s in json.loads((ckpt / "policy_preprocessor.json").read_text())["steps"]]
    assert steps.index("affordtraj_rgbd_perception") < steps.index("affordtraj_anchor")

    runtime = FakeRuntimeProcess(short / "rollout.sock")
    try:
        out = run_cli(
            "lerobot-rollout",
            [
                f"--policy.path={ckpt}",
                "--policy.device=cpu",
                *robot_args(runtime.endpoint, bag, calib),
                "--strategy.type=episodic",
                "--dataset.repo_id=local/rollout_a1",
                f"--dataset.root={tmp_path / 'rollout'}",
                "--dataset.episode_time_s=4",
                "--fps=10",
                *dataset_args,
            ],
            tmp_path,
            extra_env={"AFFORDTRAJ_LOG_LEVEL": "DEBUG"},  # each episode's anchor is logged at DEBUG
        )
    finally:
        runtime.stop()
    log = out.stdout + out.stderr
    starts = [line for line in log.splitlines() if "affordtraj anchor: episode start" in line]
    assert len(starts) == 2, log[
        -4000:
    ]  # per-episode state: a new anchor (and a new tracked object) each time
    assert "Could not return to initial position" not in log
    assert "Rollout finished" in log
