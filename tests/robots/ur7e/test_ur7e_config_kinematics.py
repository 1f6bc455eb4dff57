"""UR7e config validation, LeRobot discovery, forward kinematics and the workspace check (no hardware)."""

import math
import sys
from pathlib import Path

import draccus
import numpy as np
import pytest
import torch
import yaml
from lerobot.robots import RobotConfig
from lerobot.robots.utils import make_robot_from_config

from lerobot_affordtraj.geometry.se3 import quat_to_matrix
from lerobot_affordtraj.robots.affordtraj_ur7e import AffordTrajUR7eConfig
from lerobot_affordtraj.robots.affordtraj_ur7e.affordtraj_ur7e import AffordTrajUR7e
from lerobot_affordtraj.robots.affordtraj_ur7e.kinematics import (
    box_violation,
    forward_kinematics,
    limit_to_workspace,
    rotvec_to_matrix,
    rotvec_to_quat_wxyz,
)

from .fake_rtde_server import tcp_pose

EXAMPLE = Path(__file__).parents[3] / "examples" / "robots" / "ur7e.yaml"


def config(tmp_path, **kwargs) -> AffordTrajUR7eConfig:
    return AffordTrajUR7eConfig(robot_ip="192.0.2.1", calibration_dir=tmp_path, **kwargs)


def test_make_robot_from_config_finds_the_follower(tmp_path):
    robot = make_robot_from_config(config(tmp_path))
    assert isinstance(robot, AffordTrajUR7e)
    assert robot.name == "affordtraj_ur7e" and not robot.is_connected


def test_ur_rtde_is_needed_only_at_connect(tmp_path, monkeypatch):
    for name in ("rtde_control", "rtde_receive"):
        monkeypatch.setitem(sys.modules, name, None)  # as if ur_rtde were not installed
    robot = make_robot_from_config(config(tmp_path))
    assert isinstance(robot, AffordTrajUR7e) and robot.observation_features
    with pytest.raises(ImportError, match=r"pip install 'lerobot_policy_affordtraj\[robots\]'"):
        robot.connect()
    assert not robot.is_connected


def test_features_work_while_disconnected(tmp_path):
    robot = AffordTrajUR7e(config(tmp_path))
    joints = [f"joint_{i}.pos" for i in range(1, 7)]
    assert list(robot.action_features) == [*joints, "gripper.pos"]
    tcp = ["tcp_x.pos", "tcp_y.pos", "tcp_z.pos", "tcp_qw.pos", "tcp_qx.pos", "tcp_qy.pos", "tcp_qz.pos"]
    assert list(robot.observation_features) == [*joints, "gripper.pos", *tcp]
    assert all(v is float for v in robot.observation_features.values())
    no_gripper = AffordTrajUR7e(config(tmp_path, use_gripper=False))
    assert (
        "gripper.pos" not in no_gripper.action_features
        and "gripper.pos" not in no_gripper.observation_features
    )


def test_per_step_cap_is_derived_from_velocity_and_period(tmp_path):
    cfg = config(tmp_path, control_frequency=20.0, max_joint_velocity=0.5)
    assert cfg.servo_period == pytest.approx(0.05)
    assert cfg.joint_step_limit == pytest.approx(0.025)
    assert config(tmp_path, max_joint_step=0.01).joint_step_limit == 0.01
    robot = AffordTrajUR7e(cfg)
    assert robot.safety.max_step[:6] == (pytest.approx(0.025),) * 6 and math.isinf(robot.safety.max_step[6])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot_ip": ""}, "robot_ip"),
        ({"control_frequency": 0}, "control_frequency"),
        ({"servo_lookahead_time": 0.5}, "servo_lookahead_time"),
        ({"servo_gain": 50}, "servo_gain"),
        ({"max_joint_velocity": 4.0}, "exceeds the UR7e"),
        ({"max_joint_step": -0.1}, "max_joint_step"),
        ({"watchdog_frequency": 40.0}, "watchdog_frequency"),
        ({"joint_lower": [-1.0] * 5}, "joint_lower"),
        ({"joint_lower": [-7.0] + [-1.0] * 5}, "below the UR7e's range"),
        ({"joint_upper": [1.0, 1.0, 4.0, 1.0, 1.0, 1.0]}, "above the UR7e's range"),
        ({"joint_lower": [0.5] * 6, "joint_upper": [0.4] * 6}, "below `joint_upper`"),
        ({"workspace_lower": [0.0, 0.0]}, "workspace_lower"),
        ({"workspace_lower": [0.0, 0.0, 1.0], "workspace_upper": [1.0, 1.0, 0.5]}, "every axis"),
        ({"tcp_offset": [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0]}, "tcp_offset"),
        ({"gripper_force": 256}, "gripper_force"),
        ({"gripper_open_raw": 9, "gripper_closed_raw": 9}, "must differ"),
        ({"cycle_deadline_s": 0.0}, "cycle_deadline_s"),
    ],
)
def test_invalid_config_names_the_field(tmp_path, kwargs, match):
    kwargs = {"robot_ip": "192.0.2.1", "calibration_dir": tmp_path, **kwargs}
    with pytest.raises(ValueError, match=match):
        AffordTrajUR7eConfig(**kwargs)


def test_example_yaml_parses_into_the_record_config_sections():
    from lerobot.cameras.realsense import RealSenseCameraConfig  # noqa: F401  (registers intelrealsense)
    from lerobot.configs.dataset import DatasetRecordConfig

    data = yaml.safe_load(EXAMPLE.read_text())
    robot = draccus.decode(RobotConfig, data["robot"])
    assert isinstance(robot, AffordTrajUR7eConfig)
    assert robot.cameras["front"].use_depth and robot.control_frequency == data["dataset"]["fps"]
    assert draccus.decode(DatasetRecordConfig, data["dataset"]).fps == 30


# ---------------------------------------------------------------- kinematics
def test_fk_at_zero_matches_the_ur5e_geometry():
    # q = 0: the arm lies stretched along -x; flange at (a2 + a3, -(d4 + d6), d1 - d5).
    pose = forward_kinematics(np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_dh_fk_matches_the_fake_controllers_product_of_exponentials():
    rng = np.random.default_rng(0)
    offset = [0.01, -0.02, 0.174, 0.1, -0.2, 0.3]
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 6)
        reported = tcp_pose(q, offset)
        pose = forward_kinematics(q, offset)
        np.testing.assert_allclose(pose[:3, 3], reported[:3], atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], rotvec_to_matrix(reported[3:]), atol=1e-12)


def test_rotvec_to_quaternion_wxyz_canonical():
    rng = np.random.default_rng(1)
    for _ in range(20):
        rv = rng.normal(size=3)
        rv *= rng.uniform(0, math.pi) / np.linalg.norm(rv)
        q = rotvec_to_quat_wxyz(rv)
        assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(
            quat_to_matrix(torch.from_numpy(q)).numpy(), rotvec_to_matrix(rv), atol=1e-12
        )
    np.testing.assert_allclose(rotvec_to_quat_wxyz([0, 0, 0]), [1, 0, 0, 0])
    # A half turn about z: (0, 0, 0, 1) up to sign; canonical keeps qw = 0 with the axis as given.
    np.testing.assert_allclose(np.abs(rotvec_to_quat_wxyz([0, 0, math.pi])), [0, 0, 0, 1], atol=1e-12)


def test_workspace_target_inside_the_box_is_untouched():
    q_now = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    q_target = q_now + 0.05
    lo, hi = np.array([-0.9, -0.9, 0.0]), np.array([0.9, 0.9, 1.2])
    q, shortened = limit_to_workspace(q_now, q_target, lo, hi)
    assert not shortened and np.array_equal(q, q_target)


def test_workspace_target_leaving_the_box_is_shortened_to_the_boundary():
    q_now = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    z_now = forward_kinematics(q_now)[2, 3]
    q_target = q_now + np.array([0.0, 0.0, 0.4, 0.0, 0.0, 0.0])  # elbow: the flange drops
    assert forward_kinematics(q_target)[2, 3] < z_now - 0.05
    lo, hi = np.array([-0.9, -0.9, z_now - 0.05]), np.array([0.9, 0.9, 1.2])
    q, shortened = limit_to_workspace(q_now, q_target, lo, hi)
    assert shortened
    fraction = (q - q_now)[2] / 0.4
    assert 0.0 < fraction < 1.0
    np.testing.assert_allclose(q, q_now + fraction * (q_target - q_now))
    z = forward_kinematics(q)[2, 3]
    assert lo[2] - 1e-9 <= z < lo[2] + 2e-3  # at the boundary, within the bisection's resolution


def test_arm_outside_the_box_may_only_move_back():
    q_now = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    z_now = forward_kinematics(q_now)[2, 3]
    lo, hi = np.array([-0.9, -0.9, z_now + 0.1]), np.array([0.9, 0.9, 1.2])  # the arm starts 0.1 m below
    down = q_now + np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    q, shortened = limit_to_workspace(q_now, down, lo, hi)
    assert shortened and np.allclose(q, q_now, atol=1e-3)
    up = q_now - np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    q, shortened = limit_to_workspace(q_now, up, lo, hi)
    assert not shortened
    assert box_violation(forward_kinematics(up)[:3, 3], lo, hi) < box_violation(
        forward_kinematics(q_now)[:3, 3], lo, hi
    )
