"""Faults during LeRobot's own `record()` / `rollout()` on the real followers
with fakes at the hardware boundary.

Each test checks that the arm is stopped (UR7e: `servoStop` on the control-interface autospec, then the script
stopped and the interface closed; A1: the runtime's COMMAND session closed, which disables motion), that the
error says what happened, and that every episode saved before the fault is intact (the dataset loads with
them).

What LeRobot 0.6.1 does around our followers (these tests pin it down):

* `record()`: an exception (or Ctrl-C) in the control loop leaves `record_loop`,
  `VideoEncodingManager.__exit__` drops the episode in progress and finalizes the dataset, `record()`'s
  `finally` finalizes again, disconnects the robot and the teleoperator, and the exception propagates. Saved
  episodes survive; the partial one is lost.
* `rollout()` (episodic): the exception leaves the policy loop, the strategy's `finally` *saves the partial
  episode* (whatever frames it had), `teardown` finalizes, then (default `return_to_initial_position=True`)
  drives the arm back to its initial joints for 3 s with no policy and no perception, disconnects, and the
  exception propagates ("Rollout finished" is not logged).
"""

import json
import logging
import os
import shutil
import signal
import tempfile
from pathlib import Path

import numpy as np
import pytest

from ..cameras.recording import Box, intrinsics_from_fov, write_recording
from .a1_scene import CUBE_CENTER, CUBE_SIZE, WORKSPACE_MAX, WORKSPACE_MIN, scene, write_scene_recording
from .ur7e_rig import (
    Q0,
    UR7eRig,
    assert_nothing_left_behind,
    assert_only_clamped_targets,
    assert_stopped_on_disconnect,
    at_servo_j,
    in_process,
    record_config,
    rollout_config,
    teleop_file,
    watch_episodes,
)

pytest.importorskip("rtde_receive")
pytest.importorskip("pyrealsense2")
pytest.importorskip("open3d")

SEGMENTER = {"type": "tabletop", "table_normal": [0, 0, 1], "min_mask_pixels": 40}


@pytest.fixture(autouse=True)
def nothing_left_behind():
    yield
    assert_nothing_left_behind()


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    """(bag, calibration, teleop file) of the tabletop scene: 60 frames, enough for any test here."""
    tmp = tmp_path_factory.mktemp("scene")
    bag, calib = write_scene_recording(tmp, num_frames=60)
    return bag, calib, teleop_file(tmp / "teleop.json")


def saved_dataset(root: Path, repo_id: str):
    """The dataset on disk as a later reader loads it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root)


def assert_intact(root: Path, repo_id: str, episodes: int):
    """`episodes` complete episodes on disk: metadata, every frame readable, videos decoded."""
    ds = saved_dataset(root, repo_id)
    assert ds.meta.total_episodes == episodes
    lengths = [int(ep["length"]) for ep in ds.meta.episodes]
    assert len(ds) == sum(lengths) and all(n > 0 for n in lengths)
    for i in (0, len(ds) - 1):  # decodes colour and depth video frames at both ends
        item = ds[i]
        assert item["observation.images.front"].shape == (3, 120, 160)
        assert item["observation.images.front_depth"].shape[-2:] == (120, 160)
    return ds


def run_record(cfg, expect):
    from lerobot.scripts.lerobot_record import record

    with in_process(), pytest.raises(expect) as info:
        record(cfg)
    return info


# ---------------------------------------------------------------- record: camera frames stop
def test_camera_frames_stop_mid_recording_ur7e(tmp_path, scene_files):
    """A recording that ends in episode 2 (12 framesets; 1 s at 10 fps takes at most 11): the camera's read
    times out, `record()` raises it, the arm is stopped, episode 1 is intact. (The fault is missed only if
    both episodes together run fewer than 12 control steps, i.e. a control step takes over 160 ms.)"""
    _, calib, teleop = scene_files
    bag, _ = write_scene_recording(tmp_path, num_frames=12, name="short")
    root = tmp_path / "rec"
    with UR7eRig() as rig, watch_episodes() as watch:
        info = run_record(record_config(rig, bag, calib, root, teleop), TimeoutError)
        assert watch.episode == 1
    assert "short.bag" in str(info.value) and "ended after 12 framesets" in str(info.value)
    assert rig.stop_times and rig.stop_times[-1] > rig.servo_times[-1]
    (control,) = rig.controls
    assert_only_clamped_targets(control)
    assert_stopped_on_disconnect(control)
    assert_intact(root, "local/ur7e_rec", episodes=1)
    assert (root / "meta" / "affordtraj_cameras.json").exists()


def test_camera_frames_stop_mid_recording_a1(tmp_path, scene_files):
    """The same on the A1 (in-process fake runtime): the follower's COMMAND
    session is closed (motion disabled)."""
    from lerobot_affordtraj.cameras import RealSenseRGBDCameraConfig
    from lerobot_affordtraj.robots.affordtraj_a1 import AffordTrajA1Config

    from ..robots.a1.fake_runtime import FakeA1Runtime, FakeA1Server, pb

    _, calib, _ = scene_files
    bag, _ = write_scene_recording(tmp_path, num_frames=12, name="short")
    names = [f"joint_{i}.pos" for i in range(1, 7)] + ["gripper.pos"]
    rows = [[0.0, 0.5 + 0.01 * k, -0.5, 0.0, 0.3, 0.0, 1.0 if k >= 4 else 0.0] for k in range(30)]
    teleop = tmp_path / "a1_teleop.json"
    teleop.write_text(json.dumps({"names": names, "actions": rows}))
    root = tmp_path / "rec"
    short = Path(tempfile.mkdtemp(dir="/tmp", prefix="a1f"))  # AF_UNIX paths must be short
    runtime = FakeA1Runtime(lease_timeout_s=5.0, command_timeout_s=3.0)
    server = FakeA1Server(runtime, str(short / "a1.sock"))
    try:
        robot = AffordTrajA1Config(
            endpoint=server.endpoint,
            calibration_dir=tmp_path / "calibration",
            camera_records_root=str(root),
            cameras={
                "front": RealSenseRGBDCameraConfig(
                    playback_path=bag,
                    calibration_path=calib,
                    width=160,
                    height=120,
                    fps=10,
                    read_timeout_ms=500,
                )
            },
        )
        cfg = record_config(None, bag, calib, root, teleop, robot=robot, repo_id="local/a1_rec")
        info = run_record(cfg, TimeoutError)
    finally:
        server.stop()
        shutil.rmtree(short, ignore_errors=True)
    assert "ended after 12 framesets" in str(info.value)
    commands = [sid for sid, mode in runtime.opened if mode == pb.SESSION_MODE_COMMAND]
    assert commands and set(commands) <= set(runtime.closed)
    assert runtime.command_owner is None and not runtime.motion_enabled
    assert_intact(root, "local/a1_rec", episodes=1)


# ---------------------------------------------------------------- record: RTDE connection drops
def test_rtde_connection_drop_mid_episode(tmp_path, scene_files, caplog):
    """The controller process is killed in the 3rd control step of episode 2: the next state read fails, the
    follower stops the arm there and raises ConnectionError, `record()` propagates it; episode 1 is intact."""
    bag, calib, teleop = scene_files
    root = tmp_path / "rec"
    with UR7eRig() as rig, watch_episodes() as watch:
        rig.on_servo_j = kill = at_servo_j(watch, episode=1, count=3, action=rig.rtde.kill)
        info = run_record(record_config(rig, bag, calib, root, teleop), ConnectionError)
    assert kill.fired
    message = str(info.value)
    assert "RTDE connection to the UR controller" in message and "lost" in message
    assert "The arm was stopped" in message
    # The follower's own servoStop at the fault (logged right after it), before LeRobot disconnects
    fault = next(r for r in caplog.records if "stopped the arm" in r.getMessage())
    assert any(fault.created - 0.5 <= t <= fault.created for t in rig.stop_times), (
        fault.created,
        rig.stop_times,
    )
    assert all(t < fault.created for t in rig.servo_times)  # nothing was commanded after the fault
    (control,) = rig.controls
    assert_stopped_on_disconnect(control)
    assert_intact(root, "local/ur7e_rec", episodes=1)


# ---------------------------------------------------------------- record: Ctrl-C
@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler (KeyboardInterrupt) for the test, as in a terminal. A process started with
    SIGINT ignored (`nohup ... &`, some CI runners) inherits SIG_IGN and Python then installs no handler."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_during_record(tmp_path, scene_files, python_sigint):
    """A real SIGINT in the 3rd control step of episode 2 (inside servoJ, the worst moment): KeyboardInterrupt
    leaves `record()` after its `finally` finalized the dataset and disconnected the robot (servoStop)."""
    bag, calib, teleop = scene_files
    root = tmp_path / "rec"
    with UR7eRig() as rig, watch_episodes() as watch:
        rig.on_servo_j = ctrl_c = at_servo_j(
            watch, episode=1, count=3, action=lambda: os.kill(os.getpid(), signal.SIGINT)
        )
        info = run_record(record_config(rig, bag, calib, root, teleop), KeyboardInterrupt)
    assert ctrl_c.fired
    assert ("driver.py", "servo_j") in [
        (Path(str(e.path)).name, e.name) for e in info.traceback
    ]  # mid-servoJ
    assert rig.stop_times and rig.stop_times[-1] > rig.servo_times[-1]
    (control,) = rig.controls
    assert_stopped_on_disconnect(control)
    assert_intact(root, "local/ur7e_rec", episodes=1)


# ---------------------------------------------------------------- rollout: the object is lost
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, scene_files):
    """A policy checkpoint with the `affordtraj_rgbd_perception` step, made from one recorded episode the way
    `lerobot-train` makes one (`make_policy` + `make_pre_post_processors`, saved with `save_pretrained`) but
    without optimisation steps: the fault tests need the rollout's perception, not a trained policy."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.scripts.lerobot_record import record

    from lerobot_affordtraj.affordance.image_encoders import make_image_encoder
    from lerobot_affordtraj.affordance.memory import save_memory
    from lerobot_affordtraj.cli.build_memory import build_memory_from_dataset
    from lerobot_affordtraj.perception.rgbd_perception import PerceptionSettings
    from lerobot_affordtraj.real.enrich import enrich_dataset

    from ..helpers import make_tiny_policy

    bag, calib, teleop = scene_files
    tmp = tmp_path_factory.mktemp("ckpt")
    rec, aff = tmp / "rec", tmp / "aff"
    with UR7eRig() as rig, in_process():
        record(record_config(rig, bag, calib, rec, teleop, num_episodes=1))
    settings = PerceptionSettings(
        camera="front",
        prompt="red cube",
        segmenter=SEGMENTER,
        num_points=256,
        workspace_min=WORKSPACE_MIN,
        workspace_max=WORKSPACE_MAX,
    )
    report = enrich_dataset("local/ur7e_rec", rec, aff, settings)
    assert report.written == 1, report
    memory = build_memory_from_dataset(
        LeRobotDataset("local/ur7e_rec_affordtraj_memory", root=f"{aff}_memory"),
        "front",
        [1],
        make_image_encoder("color_shape"),
    )
    save_memory(memory, tmp / "memory.safetensors")
    dataset = LeRobotDataset("local/ur7e_rec_affordtraj", root=aff)
    policy, pre, post = make_tiny_policy(
        dataset,
        affordance_memory_path=str(tmp / "memory.safetensors"),
        anchor_camera="front",
        rgbd_perception_path=str(aff),
        num_inference_steps=2,
        pose_num_inference_steps=4,
    )
    ckpt = tmp / "pretrained_model"
    for part in (policy, pre, post):
        part.save_pretrained(ckpt)
    return ckpt


def write_cube_leaves_recording(directory: Path, calib: Path, visible: int, num_frames: int) -> Path:
    """The tabletop scene as `write_scene_recording` films it, the cube gone from frame `visible` on (pushed
    2 m aside, out of the view)."""
    gone = Box(center=(CUBE_CENTER[0], 2.0, CUBE_CENTER[2]), size=(CUBE_SIZE,) * 3, rgb=(210, 30, 30))

    def frames(i):
        return scene(i) if i < visible else [scene(i)[0], gone]

    bag = directory / "leaves.bag"
    write_recording(
        bag,
        frames,
        num_frames=num_frames,
        fps=10,
        camera_to_scene=np.asarray(json.loads(calib.read_text())["camera_to_base"]),
        color_intrinsics=intrinsics_from_fov(160, 120, 70.0),
        depth_intrinsics=intrinsics_from_fov(128, 96, 80.0),
    )
    return bag


def test_object_lost_at_rollout(tmp_path, scene_files, checkpoint, caplog):
    """The cube leaves the view in frame 3 (frame 0: the rollout's initial observation; 1, 2: the first two
    control steps): the perception step raises ObjectLostError naming the prompt, the rollout stops, the arm
    is stopped. LeRobot saves the 2-frame partial episode and drives the arm home before disconnecting."""
    from lerobot.scripts.lerobot_rollout import rollout

    from lerobot_affordtraj.perception import ObjectLostError

    _, calib, _ = scene_files
    bag = write_cube_leaves_recording(tmp_path, calib, visible=3, num_frames=8)
    root = tmp_path / "rollout"
    caplog.set_level(logging.INFO)
    with UR7eRig() as rig, in_process(), pytest.raises(ObjectLostError) as info:
        rollout(rollout_config(rig, bag, calib, checkpoint, root, episode_time_s=5))
    message = str(info.value)
    assert "'red cube'" in message and "left the view" in message
    assert info.value.prompt == "red cube"
    (control,) = rig.controls
    assert_only_clamped_targets(control)
    assert_stopped_on_disconnect(control)
    # What LeRobot did after the fault: the partial episode was saved, then the arm was driven home.
    assert "Rollout finished" not in caplog.text
    ended = next(r.created for r in caplog.records if "Episodic control loop ended" in r.getMessage())
    homing = [t for t in rig.servo_times if t > ended]
    assert len(homing) > 10, "LeRobot's teardown drove the arm back to its initial position"
    np.testing.assert_allclose(control.servoJ.call_args.args[0], Q0, atol=1e-6)  # the last target: home
    ds = assert_intact(root, "local/rollout_ur7e", episodes=1)
    assert len(ds) == 2  # the two control steps before the loss


# ---------------------------------------------------------------- rollout: Ctrl-C
def test_ctrl_c_during_rollout(tmp_path, scene_files, checkpoint, caplog, python_sigint):
    """A real SIGINT in the 2nd control step of episode 1 (LeRobot's episode 0): `rollout()`'s own handler
    turns it into a graceful shutdown (no exception). LeRobot finishes that episode's reset phase (the arm is
    driven home), saves the interrupted episode (2 frames) as a normal one, disconnects (servoStop) and logs
    "Rollout finished". (`return_to_initial_position=False` only skips the second homing at teardown, to save
    time.)"""
    from lerobot.scripts.lerobot_rollout import rollout

    bag, calib, _ = scene_files
    root = tmp_path / "rollout"
    caplog.set_level(logging.INFO)
    with UR7eRig() as rig, watch_episodes() as watch, in_process():
        rig.on_servo_j = ctrl_c = at_servo_j(
            watch, episode=0, count=2, action=lambda: os.kill(os.getpid(), signal.SIGINT)
        )
        cfg = rollout_config(rig, bag, calib, checkpoint, root, episode_time_s=5)
        cfg.return_to_initial_position = False
        rollout(cfg)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # in_process() restored it
    assert ctrl_c.fired
    assert "Shutdown signal 2 received" in caplog.text and "Rollout finished" in caplog.text
    (control,) = rig.controls
    assert_only_clamped_targets(control)
    assert_stopped_on_disconnect(control)
    np.testing.assert_allclose(control.servoJ.call_args.args[0], Q0, atol=1e-6)  # the reset phase homed it
    ds = assert_intact(root, "local/rollout_ur7e", episodes=1)
    assert len(ds) == 2
