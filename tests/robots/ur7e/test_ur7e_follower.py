"""The UR7e follower end to end, with fakes only at the hardware boundary.

* State: ur_rtde's real `RTDEReceiveInterface` reads a fake controller process speaking RTDE v2
  (`fake_rtde_server.py`).
* Commands: `RTDEControlInterface` uploads URScript to a real controller and cannot be faked on a socket, so
  it is `create_autospec(rtde_control.RTDEControlInterface)` behind our `RtdeURDriver`.
* Gripper: a fake Robotiq URCap socket server (`fake_robotiq.py`).
* Cameras: fake camera classes registered like any LeRobot camera plugin (`config_fake_camera.py`,
  `fake_camera.py`): one with `read_rgbd`, one colour only.
"""

import math
import time

import numpy as np
import pytest
import torch
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_affordtraj.geometry.se3 import quat_to_matrix
from lerobot_affordtraj.robots.affordtraj_ur7e.affordtraj_ur7e import (
    ControlDeadlineError,
    SafetyStopError,
)
from lerobot_affordtraj.robots.affordtraj_ur7e.kinematics import forward_kinematics
from lerobot_affordtraj.robots.safety import ActionRejectedError

from .config_fake_camera import UR7eTestColorCameraConfig, UR7eTestRGBDCameraConfig
from .fake_rtde_server import FakeRTDEServer
from .ur7e_helpers import JOINTS, MOTION_METHODS, Q0, wait_for


def action_from(obs, **changes) -> dict:
    action = {k: obs[k] for k in (*JOINTS, "gripper.pos")}
    action.update(changes)
    return action


# ---------------------------------------------------------------- lifecycle
def test_use_before_connect_raises_device_not_connected(make_robot, control):
    robot = make_robot()
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    with pytest.raises(DeviceNotConnectedError):
        robot.send_action(dict.fromkeys([*JOINTS, "gripper.pos"], 0.0))
    robot.disconnect()  # harmless while disconnected
    assert control.method_calls == []


def test_connect_sends_no_motion_and_arms_the_watchdog(make_robot, control, gripper_server, fake_ur):
    robot = make_robot()
    robot.connect()
    assert robot.is_connected and robot.is_calibrated
    assert robot.factory_calls == [(fake_ur.host, 30.0, False)]  # control interface paced at 1 / servo period
    control.setWatchdog.assert_called_once_with(10.0)
    for name in MOTION_METHODS:
        assert not getattr(control, name).called, f"{name} was called during connect"
    assert {c[0] for c in control.method_calls} <= {"setWatchdog", "kickWatchdog"}
    assert not any(c.startswith("SET") and "POS" in c for c in gripper_server.commands)
    with pytest.raises(DeviceAlreadyConnectedError):
        robot.connect()


def test_disconnect_stops_the_arm_and_is_idempotent(make_robot, control):
    robot = make_robot()
    robot.connect()
    robot.send_action(action_from(robot.get_observation()))
    robot.disconnect()
    assert control.servoStop.called
    assert control.stopScript.called and control.disconnect.called
    assert not robot.is_connected
    robot.disconnect()
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    # It connects again afterwards.
    robot.connect()
    assert robot.get_observation()["joint_1.pos"] == pytest.approx(Q0[0])


# ---------------------------------------------------------------- observation
def test_observation_comes_from_the_rtde_stream(make_robot, fake_ur):
    q1 = (0.3, -1.2, 1.1, -1.9, -1.4, 0.7)
    fake_ur.set_q(q1)
    robot = make_robot()
    robot.connect()
    obs = robot.get_observation()
    assert set(obs) == set(robot.observation_features)
    assert [obs[k] for k in JOINTS] == list(q1)
    assert obs["gripper.pos"] == pytest.approx(51 / 255)
    # TCP from getActualTCPPose (the fake's product-of-exponentials kinematics) = our DH forward kinematics.
    pose = forward_kinematics(q1)
    np.testing.assert_allclose([obs["tcp_x.pos"], obs["tcp_y.pos"], obs["tcp_z.pos"]], pose[:3, 3], atol=1e-9)
    quat = torch.tensor([obs[f"tcp_q{c}.pos"] for c in "wxyz"], dtype=torch.float64)
    assert quat[0] >= 0 and float(quat.norm()) == pytest.approx(1.0)
    np.testing.assert_allclose(quat_to_matrix(quat).numpy(), pose[:3, :3], atol=1e-9)
    # The state follows the controller.
    fake_ur.set_q(Q0)
    wait_for(lambda: robot.get_observation()["joint_1.pos"] == Q0[0], what="new joint state")


def test_tcp_offset_that_differs_from_the_controllers_tcp_is_caught_at_connect(make_robot, control):
    robot = make_robot(tcp_offset=[0.0, 0.0, 0.15, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="tcp_offset"):
        robot.connect()
    assert not robot.is_connected
    assert not control.setWatchdog.called


# ---------------------------------------------------------------- commands
def test_send_action_streams_servoj_with_the_configured_period_lookahead_and_gain(make_robot, control):
    robot = make_robot(
        control_frequency=25.0, watchdog_frequency=5.0, servo_lookahead_time=0.05, servo_gain=500
    )
    robot.connect()
    obs = robot.get_observation()
    kicks_before = control.kickWatchdog.call_count
    target = {k: obs[k] + 0.01 for k in JOINTS}
    sent = robot.send_action(action_from(obs, **target))
    assert [sent[k] for k in JOINTS] == pytest.approx([target[k] for k in JOINTS])
    q_sent, speed, acc, t, lookahead, gain = control.servoJ.call_args.args
    assert q_sent == pytest.approx([target[k] for k in JOINTS])
    assert (speed, acc, t, lookahead, gain) == (0.0, 0.0, pytest.approx(0.04), 0.05, 500.0)
    assert control.kickWatchdog.call_count > kicks_before
    names = [c[0] for c in control.mock_calls]
    assert names[names.index("servoJ") + 1] == "kickWatchdog"  # the watchdog is fed right after each command
    # Fixed period: the next cycle waits on the previous cycle's start.
    assert not control.waitPeriod.called
    robot.send_action(action_from(obs, **target))
    control.waitPeriod.assert_called_with(control.initPeriod.return_value)
    assert control.initPeriod.call_count == 2 and control.servoJ.call_count == 2


def test_targets_are_clamped_to_the_limits_and_rate_limited(make_robot, control):
    upper = [0.5, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi]
    robot = make_robot(joint_upper=upper, max_joint_velocity=1.5)  # 1.5 / 30 = 0.05 rad per step
    robot.connect()
    obs = robot.get_observation()
    sent = robot.send_action(
        action_from(obs, **{"joint_1.pos": 5.0, "joint_2.pos": obs["joint_2.pos"] - 1.0, "gripper.pos": 1.7})
    )
    assert sent["joint_1.pos"] == pytest.approx(Q0[0] + 0.05)  # below the limit: capped by the step
    assert sent["joint_2.pos"] == pytest.approx(Q0[1] - 0.05)
    assert sent["gripper.pos"] == 1.0
    assert control.servoJ.call_args.args[0] == pytest.approx([sent[k] for k in JOINTS])
    robot2 = make_robot(joint_upper=upper, max_joint_step=1.0)
    robot.disconnect()
    robot2.connect()
    sent = robot2.send_action(action_from(robot2.get_observation(), **{"joint_1.pos": 5.0}))
    assert sent["joint_1.pos"] == pytest.approx(0.5)  # big steps allowed: clamped to the limit


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"joint_3.pos": float("nan")}, "non-finite"),
        ({"joint_3.pos": None}, "one number"),
        ({"joint_7.pos": 0.0}, "unknown"),
    ],
)
def test_malformed_actions_are_rejected_with_nothing_sent(make_robot, control, change, match):
    robot = make_robot()
    robot.connect()
    obs = robot.get_observation()
    with pytest.raises(ActionRejectedError, match=match):
        robot.send_action(action_from(obs, **change))
    missing = action_from(obs)
    del missing["joint_6.pos"]
    with pytest.raises(ActionRejectedError, match="missing"):
        robot.send_action(missing)
    assert not control.servoJ.called and not control.servoStop.called
    robot.send_action(action_from(obs))  # the robot stays usable
    assert control.servoJ.call_count == 1


def test_a_target_leaving_the_workspace_is_shortened(make_robot, control):
    z_now = forward_kinematics(Q0)[2, 3]
    robot = make_robot(workspace_lower=[-0.9, -0.9, z_now - 0.02], max_joint_step=0.5)
    robot.connect()
    obs = robot.get_observation()
    dz = forward_kinematics(np.add(Q0, [0, 0, 0.3, 0, 0, 0]))[2, 3] - z_now
    elbow = 0.3 if dz < 0 else -0.3  # the elbow direction that lowers the TCP
    sent = robot.send_action(action_from(obs, **{"joint_3.pos": Q0[2] + elbow}))
    moved = sent["joint_3.pos"] - Q0[2]
    assert 0 < moved / elbow < 1
    z_sent = forward_kinematics([sent[k] for k in JOINTS])[2, 3]
    assert z_now - 0.02 - 1e-9 <= z_sent < z_now - 0.02 + 2e-3
    assert control.servoJ.call_args.args[0] == pytest.approx([sent[k] for k in JOINTS])


def test_gripper_commands_only_when_changed_and_round_trips(make_robot, gripper_server):
    robot = make_robot()
    robot.connect()
    obs = robot.get_observation()

    def pos_commands():
        return [c for c in gripper_server.commands if c.startswith("SET POS")]

    robot.send_action(action_from(obs, **{"gripper.pos": 0.5}))
    robot.send_action(action_from(obs, **{"gripper.pos": 0.5}))
    robot.send_action(action_from(obs, **{"gripper.pos": 0.501}))  # same Robotiq unit (128)
    assert pos_commands() == ["SET POS 128 GTO 1"]
    robot.send_action(action_from(obs, **{"gripper.pos": 0.8}))
    assert pos_commands() == ["SET POS 128 GTO 1", "SET POS 204 GTO 1"]
    wait_for(
        lambda: robot.get_observation()["gripper.pos"] == pytest.approx(0.8, abs=1 / 255),
        what="gripper at 0.8",
    )


# ---------------------------------------------------------------- faults
def test_a_control_cycle_over_its_deadline_stops_the_arm_and_raises(make_robot, control):
    robot = make_robot(cycle_deadline_s=0.2)
    robot.connect()
    obs = robot.get_observation()
    control.servoJ.side_effect = lambda *args: time.sleep(0.3) or True
    with pytest.raises(ControlDeadlineError, match="cycle_deadline_s=0.2"):
        robot.send_action(action_from(obs))
    assert control.servoStop.called
    control.servoJ.side_effect = None
    with pytest.raises(ControlDeadlineError, match="earlier fault"):
        robot.send_action(action_from(obs))
    assert control.servoJ.call_count == 1


@pytest.mark.parametrize("kind", ["protective stop", "emergency stop"])
def test_a_safety_stop_stops_the_arm_and_raises(make_robot, control, fake_ur, kind):
    robot = make_robot()
    robot.connect()
    robot.send_action(action_from(robot.get_observation()))
    if kind == "protective stop":
        fake_ur.set_protective_stop(True)
    else:
        fake_ur.set_emergency_stop(True)
    with pytest.raises(SafetyStopError, match=kind):
        wait_for(lambda: robot.get_observation() is None, what=kind)
    assert control.servoStop.called
    with pytest.raises(SafetyStopError):
        robot.send_action(dict.fromkeys([*JOINTS, "gripper.pos"], 0.0))
    assert control.servoJ.call_count == 1


def test_a_refused_servoj_stops_the_arm_and_raises(make_robot, control):
    robot = make_robot()
    robot.connect()
    control.servoJ.return_value = False
    with pytest.raises(ConnectionError, match="refused servoJ"):
        robot.send_action(action_from(robot.get_observation()))
    assert control.servoStop.called


def test_connect_refuses_a_protective_stopped_arm(make_robot, control, fake_ur, gripper_server):
    fake_ur.set_protective_stop(True)
    time.sleep(0.05)
    robot = make_robot()
    with pytest.raises(SafetyStopError, match="Clear it on the teach pendant"):
        robot.connect()
    assert not robot.is_connected and not control.setWatchdog.called
    assert control.disconnect.called  # everything opened so far was closed again
    assert not any(c.startswith("SET") for c in gripper_server.commands)


def test_a_stalled_state_stream_stops_the_arm_and_raises(make_robot, control, fake_ur):
    robot = make_robot(state_timeout_s=0.3)
    robot.connect()
    robot.get_observation()
    fake_ur.freeze()
    with pytest.raises(ConnectionError, match="stalled"):
        wait_for(lambda: robot.get_observation() is None, what="stall detection")
    assert control.servoStop.called


def test_a_gripper_that_stops_answering_stops_the_arm(make_robot, control, gripper_server):
    robot = make_robot(gripper_timeout_s=0.2)
    robot.connect()
    gripper_server.mute()
    with pytest.raises(TimeoutError, match="did not answer 'GET POS'"):
        robot.get_observation()
    assert control.servoStop.called


def test_killed_controller_mid_episode_stops_the_arm_and_raises(make_robot, control):
    with FakeRTDEServer(q0=Q0) as server:
        robot = make_robot(server=server)
        robot.connect()
        for _ in range(3):
            robot.send_action(action_from(robot.get_observation()))
        server.kill()

        def one_cycle():
            robot.send_action(action_from(robot.get_observation()))
            return False

        with pytest.raises(ConnectionError, match="lost") as info:
            wait_for(one_cycle, what="connection loss detection")
        assert "The arm was stopped" in str(info.value)
        assert control.servoStop.called
        servoj_calls = control.servoJ.call_count
        with pytest.raises(ConnectionError, match="earlier fault"):
            robot.get_observation()
        assert control.servoJ.call_count == servoj_calls
        robot.disconnect()
        assert not robot.is_connected


def test_keepalive_feeds_the_watchdog_and_ends_idle_servoing(make_robot, control):
    robot = make_robot(command_timeout_s=0.2)
    robot.connect()
    obs = robot.get_observation()
    robot.send_action(action_from(obs))
    kicks = control.kickWatchdog.call_count
    wait_for(lambda: control.servoStop.called, what="idle servoStop")
    wait_for(lambda: control.kickWatchdog.call_count >= kicks + 2, what="keepalive kicks")
    assert control.servoStop.call_count == 1
    robot.send_action(action_from(obs))  # servoing starts again
    assert control.servoJ.call_count == 2


# ---------------------------------------------------------------- cameras
def test_cameras_colour_and_depth_from_one_call(make_robot):
    cameras = {
        "front": UR7eTestRGBDCameraConfig(width=8, height=6, fps=30, use_depth=True),
        "side": UR7eTestColorCameraConfig(width=4, height=2, fps=30),
    }
    robot = make_robot(cameras=cameras)
    features = robot.observation_features
    assert (
        features["front"] == (6, 8, 3)
        and features["front_depth"] == (6, 8, 1)
        and features["side"] == (2, 4, 3)
    )
    robot.connect()
    obs = robot.get_observation()
    assert obs["front"].shape == (6, 8, 3) and obs["front"].dtype == np.uint8
    assert obs["front_depth"].shape == (6, 8, 1) and obs["front_depth"].dtype == np.uint16
    assert obs["side"].shape == (2, 4, 3) and "side_depth" not in obs
    assert robot.cameras["front"].reads == 1 and robot.cameras["side"].reads == 1
    robot.disconnect()
    assert not robot.cameras["front"].is_connected


def test_a_depth_camera_that_reads_no_depth_is_refused(make_robot):
    cameras = {"side": UR7eTestColorCameraConfig(width=4, height=2, fps=30)}
    cameras["side"].use_depth = True  # a colour-only camera class with a depth flag
    with pytest.raises(ValueError, match="reads no depth"):
        make_robot(cameras=cameras)
