"""Hand-guided recording on the UR7e: `--robot.freedrive=true` + `--teleop.type=affordtraj_ur7e_freedrive`.

The teleoperator reads the joints with ur_rtde's real `RTDEReceiveInterface` from the fake controller process
(the operator moving the arm = `set_q`); the follower's control path is the autospec `RTDEControlInterface`;
the gripper is the fake Robotiq server. Fixtures come from `test_ur7e_follower.py`.
"""

import os
import time

import numpy as np
import pytest
from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.utils import make_teleoperator_from_config

from lerobot_affordtraj.teleoperators import AffordTrajUR7eFreedriveConfig
from lerobot_affordtraj.teleoperators.affordtraj_ur7e_freedrive.affordtraj_ur7e_freedrive import (
    AffordTrajUR7eFreedrive,
)

from .ur7e_helpers import JOINTS, MOTION_METHODS, Q0, wait_for


@pytest.fixture
def commands(tmp_path):
    """A FIFO standing in for the operator's terminal: write lines to it, the teleoperator reads them."""
    path = tmp_path / "gripper.fifo"
    os.mkfifo(path)
    return path


@pytest.fixture
def teleop(fake_ur, commands):
    made = []

    def build(**overrides):
        kwargs = {"robot_ip": fake_ur.host, "gripper_commands_path": str(commands), "state_timeout_s": 10.0}
        cfg = AffordTrajUR7eFreedriveConfig(**{**kwargs, **overrides})
        t = make_teleoperator_from_config(cfg)
        made.append(t)
        return t

    yield build
    for t in made:
        if t.is_connected:
            t.disconnect()


def connect_with_operator(teleop_obj, commands):
    """Connect (opening the FIFO's read end, non-blocking) and return the operator's write end."""
    teleop_obj.connect()
    return open(commands, "w", buffering=1)


def test_registered_and_needs_the_robot_address():
    assert TeleoperatorConfig.get_choice_class("affordtraj_ur7e_freedrive") is AffordTrajUR7eFreedriveConfig
    with pytest.raises(ValueError, match="robot_ip"):
        AffordTrajUR7eFreedriveConfig()
    with pytest.raises(ValueError, match="gripper_start"):
        AffordTrajUR7eFreedriveConfig(robot_ip="10.0.0.2", gripper_start=0.5)


def test_hand_guided_recording_cycle(teleop, commands, make_robot, control, fake_ur, gripper_server):
    robot = make_robot(freedrive=True, command_timeout_s=60.0)  # no idle pause between the commands below
    robot.connect()
    for name in MOTION_METHODS:  # connect moves nothing and does not enter freedrive yet
        assert not getattr(control, name).called, name
    t = teleop()
    assert type(t) is AffordTrajUR7eFreedrive and list(t.action_features) == list(robot.action_features)
    operator = connect_with_operator(t, commands)

    action = t.get_action()
    assert [action[k] for k in JOINTS] == pytest.approx(Q0) and action["gripper.pos"] == 0.0
    sent = robot.send_action(action)
    control.teachMode.assert_called_once()
    assert sent == pytest.approx(action)

    # The operator moves the arm: the teleoperator reports where it is, the follower never commands it.
    q1 = tuple(np.asarray(Q0) + [0.02, -0.01, 0.03, 0.0, 0.01, -0.02])
    fake_ur.set_q(q1)
    wait_for(lambda: t.get_action()["joint_1.pos"] == pytest.approx(q1[0]), what="the new joints")
    operator.write("c\n")
    wait_for(lambda: t.get_action()["gripper.pos"] == 1.0, what="the close command")
    # The follower reports the joints it measures on its own RTDE stream, which may trail the teleoperator's
    # by a cycle on a loaded machine: wait until it sees the operator's motion too.
    wait_for(
        lambda: robot.get_observation()["joint_1.pos"] == pytest.approx(q1[0]), what="the follower's joints"
    )
    sent = robot.send_action(t.get_action())
    assert [sent[k] for k in JOINTS] == pytest.approx(q1) and sent["gripper.pos"] == 1.0
    assert not control.servoJ.called
    control.teachMode.assert_called_once()  # still in freedrive
    wait_for(
        lambda: any(c.startswith("SET POS 255") for c in gripper_server.commands), what="the gripper command"
    )
    operator.write("\n")  # toggles back open
    wait_for(lambda: t.get_action()["gripper.pos"] == 0.0, what="the toggle")

    robot.disconnect()
    control.endTeachMode.assert_called()  # freedrive ends with the connection
    operator.close()


def test_action_that_is_not_this_arm_is_refused(make_robot, control, fake_ur):
    robot = make_robot(freedrive=True)
    robot.connect()
    action = {**dict(zip(JOINTS, Q0, strict=True)), "gripper.pos": 0.0}
    action["joint_3.pos"] += 0.2
    with pytest.raises(ValueError, match="freedrive_tolerance"):
        robot.send_action(action)
    assert not control.teachMode.called and not control.servoJ.called


def test_pause_ends_freedrive_and_the_next_command_resumes_it(make_robot, control, fake_ur):
    robot = make_robot(freedrive=True, command_timeout_s=0.2)
    robot.connect()
    action = {**dict(zip(JOINTS, Q0, strict=True)), "gripper.pos": 0.0}
    robot.send_action(action)
    assert control.teachMode.call_count == 1
    wait_for(
        lambda: control.endTeachMode.called, what="freedrive ended while idle"
    )  # e.g. an episode is saved
    time.sleep(0.05)
    robot.send_action(action)
    assert control.teachMode.call_count == 2


def test_stale_state_raises(teleop, commands, fake_ur):
    t = teleop(state_timeout_s=0.3)
    operator = connect_with_operator(t, commands)
    t.get_action()
    fake_ur.freeze(True)
    with pytest.raises(ConnectionError, match="stalled|No new state"):
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            t.get_action()
            time.sleep(0.05)
    operator.close()


def test_disconnect_never_waits_for_the_operator(teleop, commands):
    """The operator's end stays open and silent: disconnect still returns at once."""
    t = teleop()
    operator = connect_with_operator(t, commands)
    t0 = time.monotonic()
    t.disconnect()
    assert time.monotonic() - t0 < 1.5 and not t.is_connected
    operator.close()


def test_missing_command_file_names_the_field(teleop, tmp_path):
    t = teleop(gripper_commands_path=str(tmp_path / "nope.fifo"))
    with pytest.raises(FileNotFoundError, match="gripper_commands_path"):
        t.connect()
    assert not t.is_connected
