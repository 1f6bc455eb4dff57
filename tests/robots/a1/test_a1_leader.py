"""The `affordtraj_a1_leader` teleoperator: the published Galaxea A1 SO-leader (its real class, its Feetech
bus replaced at the hardware boundary by an autospec of LeRobot's `FeetechMotorsBus`), mapped to
`affordtraj_a1`."""

import math
from unittest import mock

import numpy as np
import pytest

pytest.importorskip("lerobot_teleoperator_galaxea_a1_so_leader")

from lerobot.motors.feetech import FeetechMotorsBus
from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot_teleoperator_galaxea_a1_so_leader import GalaxeaA1SOLeader

from lerobot_affordtraj.robots.affordtraj_a1.config_affordtraj_a1 import ACTION_NAMES
from lerobot_affordtraj.teleoperators import AffordTrajA1LeaderConfig
from lerobot_affordtraj.teleoperators.affordtraj_a1_leader.affordtraj_a1_leader import AffordTrajA1Leader

LEADER_MOTORS = [f"joint{i}" for i in range(6)] + ["gripper"]


def leader_with_bus(tmp_path, degrees, gripper, **overrides):
    """An `affordtraj_a1_leader` whose published leader reads `degrees` (6) and `gripper` (0..100)."""
    cfg = AffordTrajA1LeaderConfig(
        id="test", calibration_dir=tmp_path / "cal", port="/dev/ttyFAKE0", **overrides
    )
    teleop = make_teleoperator_from_config(cfg)
    bus = mock.create_autospec(FeetechMotorsBus, instance=True)
    bus.is_connected = False
    bus.is_calibrated = True

    def _connect(*args, **kwargs):
        bus.is_connected = True

    def _disconnect(*args, **kwargs):
        bus.is_connected = False

    bus.connect.side_effect = _connect
    bus.disconnect.side_effect = _disconnect
    bus.sync_read.side_effect = lambda name, *a, **k: {
        **{m: float(d) for m, d in zip(LEADER_MOTORS[:6], degrees, strict=True)},
        "gripper": float(gripper),
    }
    teleop.leader.bus = bus
    return teleop, bus


def test_registered_and_built_by_the_factory(tmp_path):
    assert TeleoperatorConfig.get_choice_class("affordtraj_a1_leader") is AffordTrajA1LeaderConfig
    teleop, _ = leader_with_bus(tmp_path, [0] * 6, 0)
    assert type(teleop) is AffordTrajA1Leader and type(teleop.leader) is GalaxeaA1SOLeader
    assert teleop.leader.config.port == "/dev/ttyFAKE0" and teleop.leader.id == "test"
    assert list(teleop.action_features) == list(ACTION_NAMES)  # exactly what affordtraj_a1 takes
    assert teleop.feedback_features == {}


def test_maps_degrees_and_gripper_range(tmp_path):
    signs, offsets = [1, -1, 1, 1, -1, 1], [0.0, 0.5, -1.0, 0.0, 0.0, 0.25]
    degrees = [10, 20, -30, 0, 45, -90]
    teleop, bus = leader_with_bus(
        tmp_path,
        degrees,
        75,
        joint_signs=signs,
        joint_offsets_rad=offsets,
        gripper_open_value=100,
        gripper_closed_value=20,
    )
    teleop.connect()
    assert teleop.is_connected
    bus.connect.assert_called_once()
    action = teleop.get_action()
    bus.sync_read.assert_called_with("Present_Position")
    expected = [s * math.radians(d) + o for s, d, o in zip(signs, degrees, offsets, strict=True)]
    np.testing.assert_allclose([action[f"joint_{i}.pos"] for i in range(1, 7)], expected, atol=1e-12)
    assert action["gripper.pos"] == pytest.approx((75 - 100) / (20 - 100))  # 0.3125 of the way to closed
    teleop.disconnect()
    assert not teleop.is_connected


@pytest.mark.parametrize(
    ("reading", "expected"), [(-5.0, 0.0), (0.0, 0.0), (50.0, 0.5), (100.0, 1.0), (130.0, 1.0)]
)
def test_gripper_is_clipped_to_unit_range(tmp_path, reading, expected):
    teleop, _ = leader_with_bus(tmp_path, [0] * 6, reading)
    teleop.connect()
    try:
        assert teleop.get_action()["gripper.pos"] == pytest.approx(expected)
    finally:
        teleop.disconnect()


def test_non_finite_reading_is_refused(tmp_path):
    teleop, _ = leader_with_bus(tmp_path, [0, 0, float("nan"), 0, 0, 0], 0)
    teleop.connect()
    try:
        with pytest.raises(ValueError, match="finite"):
            teleop.get_action()
    finally:
        teleop.disconnect()


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"joint_signs": [1, 1, 1]}, "joint_signs"),
        ({"joint_signs": [1, 1, 1, 1, 1, 2]}, "1 or -1"),
        ({"joint_offsets_rad": [0, 0, 0, 0, 0, float("inf")]}, "joint_offsets_rad"),
        ({"gripper_open_value": 40, "gripper_closed_value": 40}, "two different"),
        ({"gripper_closed_value": 140}, r"\[0, 100\]"),
    ],
)
def test_bad_config_names_the_field(overrides, match):
    with pytest.raises(ValueError, match=match):
        AffordTrajA1LeaderConfig(port="/dev/ttyFAKE0", **overrides)


def test_leader_drives_the_a1_follower(tmp_path, runtime, connect):
    """The mapped action is what `lerobot-record` hands the follower (identity processors): it is accepted."""
    robot = connect()
    obs = robot.get_observation()
    home = [obs[f"joint_{i}.pos"] for i in range(1, 7)]
    degrees = [2.0, -1.0, 0.5, 0.0, 1.5, -2.0]  # a small hand motion away from the matched pose
    teleop, _ = leader_with_bus(tmp_path, degrees, 100, joint_offsets_rad=home)
    teleop.connect()
    try:
        action = teleop.get_action()
        sent = robot.send_action(action)
    finally:
        teleop.disconnect()
    assert sent == pytest.approx(action)
    assert sent["gripper.pos"] == 1.0
    np.testing.assert_allclose(
        [sent[f"joint_{i}.pos"] for i in range(1, 7)], np.asarray(home) + np.radians(degrees), atol=1e-9
    )
    assert len(runtime.commands) == 1


def test_documented_cli_flags_parse():
    from dataclasses import dataclass

    import draccus

    @dataclass
    class Cli:
        teleop: TeleoperatorConfig

    cli = draccus.parse(
        Cli,
        args=[
            "--teleop.type=affordtraj_a1_leader",
            "--teleop.id=a1_leader",
            "--teleop.port=/dev/serial/by-id/leader",
            "--teleop.joint_signs=[1,-1,1,1,1,1]",
            "--teleop.joint_offsets_rad=[0,0.1,0,0,0,0]",
            "--teleop.gripper_open_value=0",
            "--teleop.gripper_closed_value=100",
        ],
    )
    assert isinstance(cli.teleop, AffordTrajA1LeaderConfig)
    assert cli.teleop.joint_signs == [1, -1, 1, 1, 1, 1] and cli.teleop.joint_offsets_rad[1] == 0.1
