"""The real `AffordTrajA1` follower driving an in-process fake A1 Runtime (real gRPC server, unix socket)."""

import itertools
import logging
import math
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

import draccus
import numpy as np
import pytest
from galaxea_a1_protocol import A1RuntimeClient, SessionMode
from galaxea_a1_protocol.v1 import a1_runtime_pb2 as pb
from lerobot.cameras.realsense import RealSenseCameraConfig
from lerobot.robots.config import RobotConfig
from lerobot.robots.utils import make_robot_from_config
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_affordtraj.robots.affordtraj_a1 import AffordTrajA1Config
from lerobot_affordtraj.robots.affordtraj_a1.affordtraj_a1 import AffordTrajA1
from lerobot_affordtraj.robots.affordtraj_a1.config_affordtraj_a1 import (
    A1_JOINT_LOWER,
    A1_JOINT_UPPER,
    ACTION_NAMES,
    JOINT_NAMES,
    TCP_POSE_NAMES,
)
from lerobot_affordtraj.robots.safety import ActionRejectedError

from ...helpers import PROBE_TIMEOUT_S
from .a1_helpers import make_config, wait_for
from .fake_runtime import GRIPPER, JOINTS, TCP_NAMES, FakeA1Runtime, FakeA1Server

BIG_STEP = [10.0] * 6  # no per-step cap, to look at clamping alone


@pytest.fixture(autouse=True)
def no_thread_left_behind():
    yield
    assert wait_for(lambda: not [t for t in threading.enumerate() if t.name == "affordtraj-a1-heartbeat"]), (
        "a heartbeat thread outlived its robot"
    )


def action_from(obs: dict, **changes) -> dict:
    action = {n: obs[n] for n in ACTION_NAMES}
    action.update({k.replace("__", "."): v for k, v in changes.items()})
    return action


# ---------------------------------------------------------------------------- config, registration, features


def test_registered_and_built_by_make_robot_from_config(tmp_path):
    assert RobotConfig.get_choice_class("affordtraj_a1") is AffordTrajA1Config
    robot = make_robot_from_config(make_config("unix:///tmp/none.sock", tmp_path))
    assert type(robot) is AffordTrajA1
    assert not robot.is_connected and robot.is_calibrated


def test_cli_flags_parse(tmp_path):
    @dataclass
    class Cli:
        robot: RobotConfig

    cli = draccus.parse(
        Cli,
        args=[
            "--robot.type=affordtraj_a1",
            "--robot.endpoint=unix:///tmp/galaxea-a1-runtime/robot-service.sock",
            "--robot.max_joint_step_rad=[0.05,0.05,0.05,0.1,0.1,0.1]",
            "--robot.gripper_open_mm=60",
            f"--robot.tcp_pose_names=[{','.join(TCP_NAMES)}]",
        ],
    )
    assert isinstance(cli.robot, AffordTrajA1Config)
    assert cli.robot.max_joint_step_rad[3] == 0.1 and cli.robot.gripper_open_mm == 60
    assert cli.robot.tcp_pose_names == list(TCP_NAMES)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"endpoint": "tcp://10.0.0.2:50051"}, "endpoint"),
        ({"endpoint": "unix://relative.sock"}, "endpoint"),
        ({"endpoint": "unix:///" + "d" * 120 + ".sock"}, "endpoint"),
        ({"rpc_timeout_s": 0.0}, "rpc_timeout_s"),
        ({"heartbeat_period_s": float("nan")}, "heartbeat_period_s"),
        ({"joint_lower_limits": [0.0] * 5}, "joint_lower_limits"),
        ({"joint_upper_limits": [-3.0] * 6}, "joint_1 limits"),
        ({"max_joint_step_rad": [0.1, 0.1, 0.1, 0.1, 0.1, -1.0]}, "max_joint_step_rad[5]"),
        ({"gripper_open_mm": 120.0}, "gripper_open_mm"),
        ({"gripper_open_mm": 0.0}, "gripper_open_mm"),
        ({"runtime_gripper_stroke_mm": [104.0, 0.0]}, "runtime_gripper_stroke_mm"),
        ({"tcp_pose_names": ["x", "y", "z"]}, "tcp_pose_names"),
        ({"client_name": "my client"}, "client_name"),
    ],
)
def test_config_rejects_bad_values(tmp_path, overrides, field):
    overrides = {"endpoint": "unix:///tmp/a1.sock", **overrides}
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make_config(overrides.pop("endpoint"), tmp_path, **overrides)


def test_features_while_disconnected(tmp_path):
    robot = AffordTrajA1(make_config("unix:///tmp/none.sock", tmp_path))
    assert list(robot.action_features) == [*JOINT_NAMES, "gripper.pos"]
    assert robot.observation_features == dict.fromkeys(ACTION_NAMES, float)
    assert all(n.endswith(".pos") for n in robot.action_features)  # lerobot-rollout forwards only .pos/.vel

    cams = {
        "front": RealSenseCameraConfig(
            serial_number_or_name="0001", fps=30, width=64, height=48, use_depth=True
        ),
        "wrist": RealSenseCameraConfig(serial_number_or_name="0002", fps=30, width=32, height=24),
    }
    robot = AffordTrajA1(
        make_config("unix:///tmp/none.sock", tmp_path, cameras=cams, tcp_pose_names=list(TCP_NAMES))
    )
    features = robot.observation_features
    assert features["front"] == (48, 64, 3) and features["front_depth"] == (48, 64, 1)
    assert features["wrist"] == (24, 32, 3) and "wrist_depth" not in features
    assert [n for n in features if n.startswith("tcp_")] == list(TCP_POSE_NAMES)
    assert list(robot.action_features) == list(ACTION_NAMES)  # the TCP pose is observation only


def test_missing_grpc_names_the_fix(tmp_path, monkeypatch):
    import lerobot_affordtraj.robots.affordtraj_a1 as package

    monkeypatch.setitem(sys.modules, "grpc", None)  # what `import grpc` sees when grpcio is not installed
    monkeypatch.delitem(sys.modules, "lerobot_affordtraj.robots.affordtraj_a1.runtime_link", raising=False)
    monkeypatch.delattr(package, "runtime_link", raising=False)
    with pytest.raises(ValueError, match=r"pip install 'lerobot_policy_affordtraj\[robots\]'"):
        make_robot_from_config(make_config("unix:///tmp/none.sock", tmp_path))


def test_plugin_import_stays_light():
    code = (
        "import sys, lerobot_affordtraj.robots.affordtraj_a1; "
        "heavy = [m for m in ('grpc', 'galaxea_a1_protocol') if m in sys.modules]; "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=PROBE_TIMEOUT_S)


def test_use_before_connect_raises(tmp_path):
    robot = AffordTrajA1(make_config("unix:///tmp/none.sock", tmp_path))
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    with pytest.raises(DeviceNotConnectedError):
        robot.send_action(dict.fromkeys(ACTION_NAMES, 0.0))
    robot.disconnect()  # nothing to do, no error


# ---------------------------------------------------------------------------- connect and observe


def test_connect_moves_nothing_and_observes(runtime, connect):
    robot = connect()
    assert robot.is_connected
    assert runtime.commands == [] and not runtime.motion_enabled  # no Command during connect
    modes = sorted(mode for _, mode in runtime.opened)
    assert modes == [pb.SESSION_MODE_OBSERVE, pb.SESSION_MODE_COMMAND]

    obs = robot.get_observation()
    assert list(obs) == list(ACTION_NAMES)
    assert [obs[n] for n in JOINT_NAMES] == runtime.joints
    assert obs["gripper.pos"] == 0.0  # runtime stroke fully open (normalised 1) -> gripper.pos 0
    assert runtime.commands == []
    assert wait_for(lambda: runtime.heartbeats > 0)
    with pytest.raises(DeviceAlreadyConnectedError):
        robot.connect()


def test_gripper_units_configurable(runtime, connect):
    runtime.gripper = 0.25  # 26 mm of the runtime's 0..104 mm
    robot = connect(gripper_open_mm=60.0)  # a G1 gripper: 60 mm is fully open
    obs = robot.get_observation()
    assert obs["gripper.pos"] == pytest.approx(1 - 26 / 60)
    robot.send_action(action_from(obs, gripper__pos=0.0))
    assert runtime.gripper == pytest.approx(60 / 104)
    robot.send_action(action_from(obs, gripper__pos=1.0))
    assert runtime.gripper == 0.0


def test_tcp_pose_when_reported(socket_path, tmp_path):
    runtime = FakeA1Runtime(report_tcp=True)
    srv = FakeA1Server(runtime, socket_path)
    robot = AffordTrajA1(make_config(srv.endpoint, tmp_path, tcp_pose_names=list(TCP_NAMES)))
    try:
        robot.connect()
        obs = robot.get_observation()
        assert set(robot.observation_features) == set(obs)
        pose = [obs[n] for n in TCP_POSE_NAMES]
        assert pose[:3] == pytest.approx([0.3, -0.02, 0.25])  # mm -> m
        assert pose[3:] == pytest.approx([0.5, -0.5, 0.5, -0.5])  # unit, sign-canonical (qw >= 0)
        robot.disconnect()

        untracked = AffordTrajA1(make_config(srv.endpoint, tmp_path))
        untracked.connect()
        assert not any(n.startswith("tcp_") for n in untracked.get_observation())
        untracked.disconnect()
    finally:
        robot.disconnect()
        srv.stop()


def test_missing_tcp_pose_fails_connect_cleanly(runtime, server, tmp_path):
    robot = AffordTrajA1(make_config(server.endpoint, tmp_path, tcp_pose_names=list(TCP_NAMES)))
    with pytest.raises(ValueError, match="tcp_pose_names"):
        robot.connect()
    assert not robot.is_connected and runtime.sessions == {}


def test_manifest_mismatch_fails_connect_cleanly(socket_path, tmp_path):
    runtime = FakeA1Runtime(action_names=JOINTS)  # no gripper action
    srv = FakeA1Server(runtime, socket_path)
    try:
        robot = AffordTrajA1(make_config(srv.endpoint, tmp_path))
        with pytest.raises(ValueError, match="action features"):
            robot.connect()
        assert not robot.is_connected and runtime.sessions == {} and runtime.commands == []
    finally:
        srv.stop()


def test_runtime_fault_refuses_connect(socket_path, tmp_path):
    runtime = FakeA1Runtime(health_status="fault")
    srv = FakeA1Server(runtime, socket_path)
    try:
        with pytest.raises(ConnectionError, match="fault"):
            AffordTrajA1(make_config(srv.endpoint, tmp_path)).connect()
        assert runtime.sessions == {}
    finally:
        srv.stop()


def test_unreachable_runtime_fails_fast(socket_path, tmp_path):
    robot = AffordTrajA1(make_config(f"unix://{socket_path}", tmp_path))
    start = time.monotonic()
    with pytest.raises(ConnectionError, match="unreachable"):
        robot.connect()
    assert time.monotonic() - start < 2.5 and not robot.is_connected


def test_command_access_taken_by_another_client(runtime, server, tmp_path):
    # the protocol package's own client, as another program (a teleop app, a second LeRobot) would use it
    other = A1RuntimeClient(endpoint=server.endpoint, mode=SessionMode.COMMAND, client_name="teleop")
    other.connect()
    try:
        robot = AffordTrajA1(make_config(server.endpoint, tmp_path))
        with pytest.raises(ConnectionError, match="another client"):
            robot.connect()
        assert not robot.is_connected
        assert list(runtime.sessions) == [runtime.command_owner]  # our observation session was closed again
    finally:
        other.disconnect()


# ---------------------------------------------------------------------------- actions


def test_command_follows_and_returns_what_was_sent(runtime, connect):
    robot = connect()
    obs = robot.get_observation()
    action = action_from(obs, joint_1__pos=obs["joint_1.pos"] + 0.05, gripper__pos=0.5)
    sent = robot.send_action(action)
    assert sent == pytest.approx(action)
    assert runtime.motion_enabled and len(runtime.commands) == 1
    assert robot.get_observation() == pytest.approx(sent)  # the simulated arm followed


def test_clamps_to_limits(runtime, connect):
    robot = connect(max_joint_step_rad=BIG_STEP)
    obs = robot.get_observation()
    sent = robot.send_action(action_from(obs, joint_2__pos=-3.0, joint_3__pos=1.0, joint_5__pos=9.0))
    assert sent["joint_2.pos"] == A1_JOINT_LOWER[1]
    assert sent["joint_3.pos"] == A1_JOINT_UPPER[2]
    assert sent["joint_5.pos"] == A1_JOINT_UPPER[4]
    assert runtime.rejected == []  # the runtime never saw an out-of-limit command
    assert runtime.joints[1:3] == [A1_JOINT_LOWER[1], A1_JOINT_UPPER[2]]


def test_tighter_manifest_limits_are_intersected(socket_path, tmp_path, caplog):
    lower = (-1.0, -0.1, -3.0, -2.8798, -1.6581, -2.8798)
    upper = (1.0, 3.2289, 0.0, 2.8798, 1.6581, 2.8798)
    runtime = FakeA1Runtime(lower=lower, upper=upper)
    srv = FakeA1Server(runtime, socket_path)
    robot = AffordTrajA1(make_config(srv.endpoint, tmp_path, max_joint_step_rad=BIG_STEP))
    try:
        with caplog.at_level(logging.INFO):
            robot.connect()
        assert "tighter" in caplog.text and "joint_1.pos" in caplog.text
        lo, hi = robot.limits
        assert lo[:3] == (-1.0, -0.1, -3.0) and hi[:3] == (1.0, 3.2289, 0.0)
        sent = robot.send_action(action_from(robot.get_observation(), joint_1__pos=2.5, joint_3__pos=-3.2))
        assert sent["joint_1.pos"] == 1.0 and sent["joint_3.pos"] == -3.0
        assert runtime.rejected == []
    finally:
        robot.disconnect()
        srv.stop()


def test_per_step_cap(runtime, connect):
    robot = connect(max_joint_step_rad=[0.05] * 6, max_gripper_step=0.2)
    start = robot.get_observation()
    sent = robot.send_action(action_from(start, joint_1__pos=1.0, joint_4__pos=-1.0, gripper__pos=1.0))
    assert sent["joint_1.pos"] == pytest.approx(start["joint_1.pos"] + 0.05)
    assert sent["joint_4.pos"] == pytest.approx(start["joint_4.pos"] - 0.05)
    assert sent["gripper.pos"] == pytest.approx(0.2)
    for _ in range(3):
        sent = robot.send_action(action_from(start, joint_1__pos=1.0))
    assert sent["joint_1.pos"] == pytest.approx(
        start["joint_1.pos"] + 0.2
    )  # 4 capped steps from the measured


@pytest.mark.parametrize(
    "bad",
    [
        {"joint_1.pos": float("nan")},
        {"gripper.pos": float("inf")},
        {"joint_7.pos": 0.0},
        {"joint_1.pos": [0.1, 0.2]},
        "missing",
    ],
)
def test_malformed_actions_rejected_nothing_sent(runtime, connect, bad):
    robot = connect()
    obs = robot.get_observation()
    action = action_from(obs)
    if bad == "missing":
        del action["joint_6.pos"]
    else:
        action.update(bad)
    with pytest.raises(ActionRejectedError, match="Nothing was sent"):
        robot.send_action(action)
    assert runtime.commands == []
    robot.send_action(action_from(obs))  # a rejected action is not a fault
    assert len(runtime.commands) == 1


def test_measured_outside_limits_by_more_than_a_step_is_refused(runtime, connect):
    runtime.joints[2] = 0.3  # joint_3 measured above its upper limit 0.0 by more than the 0.1 rad step
    robot = connect()
    obs = robot.get_observation()
    with pytest.raises(ActionRejectedError, match="joint_3.pos"):
        robot.send_action(action_from(obs))
    assert runtime.commands == [] and runtime.rejected == []


def test_sequence_contract_over_many_commands(runtime, connect):
    robot = connect()
    rng = np.random.default_rng(0)
    obs = robot.get_observation()
    for _ in range(150):
        target = {n: obs[n] + float(rng.uniform(-0.2, 0.2)) for n in JOINT_NAMES}
        target["gripper.pos"] = float(rng.uniform(-0.5, 1.5))
        robot.send_action(target)
        obs = robot.get_observation()
    cmds = runtime.commands
    assert [c.sequence for c in cmds] == list(range(1, 151))
    assert len({c.session_id for c in cmds}) == 1
    assert all(b.sent_monotonic_ns > a.sent_monotonic_ns for a, b in itertools.pairwise(cmds))
    assert runtime.rejected == []
    for c in cmds:
        for name, lo, hi in zip(JOINTS, A1_JOINT_LOWER, A1_JOINT_UPPER, strict=True):
            assert lo <= c.values[name] <= hi
        assert 0.0 <= c.values[GRIPPER] <= 1.0


# ---------------------------------------------------------------------------- idle gaps and faults


def test_idle_gap_between_episodes(socket_path, tmp_path, caplog):
    """Heartbeats keep observing alive; the command session the runtime closed for idleness is renewed."""
    runtime = FakeA1Runtime(lease_timeout_s=0.5, command_timeout_s=0.2)
    srv = FakeA1Server(runtime, socket_path)
    robot = AffordTrajA1(make_config(srv.endpoint, tmp_path))
    try:
        robot.connect()
        robot.send_action(action_from(robot.get_observation()))
        time.sleep(
            0.6
        )  # longer than the lease and the command timeout, as while lerobot-record saves an episode
        runtime.expire()
        assert not runtime.motion_enabled  # the runtime released command access: the arm holds
        with caplog.at_level(logging.WARNING):
            obs = robot.get_observation()  # the observation session is alive thanks to heartbeats
            robot.send_action(action_from(obs, joint_1__pos=obs["joint_1.pos"] + 0.01))
        assert "new command session" in caplog.text
        sessions = [c.session_id for c in runtime.commands]
        assert len(set(sessions)) == 2 and [c.sequence for c in runtime.commands] == [1, 1]
        assert runtime.motion_enabled and runtime.rejected == []
    finally:
        robot.disconnect()
        srv.stop()


def test_idle_command_session_without_renewal_raises(socket_path, tmp_path):
    runtime = FakeA1Runtime(command_timeout_s=0.15)
    srv = FakeA1Server(runtime, socket_path)
    robot = AffordTrajA1(make_config(srv.endpoint, tmp_path, renew_idle_command_session=False))
    try:
        robot.connect()
        robot.send_action(action_from(robot.get_observation()))
        time.sleep(0.2)
        with pytest.raises(ConnectionError, match="command timeout"):
            robot.send_action(action_from(robot.get_observation()))
        with pytest.raises(ConnectionError, match="earlier fault"):
            robot.get_observation()
        assert len(runtime.commands) == 1
    finally:
        robot.disconnect()
        srv.stop()


def test_server_dies_mid_episode(runtime, server, connect):
    robot = connect()
    for _ in range(5):
        robot.send_action(action_from(robot.get_observation()))
    server.stop()
    start = time.monotonic()
    with pytest.raises(ConnectionError, match="unreachable"):
        robot.send_action(action_from(dict.fromkeys(ACTION_NAMES, 0.0)))
    with pytest.raises(ConnectionError, match="earlier fault"):
        robot.get_observation()
    robot.disconnect()  # no hang, no error
    assert time.monotonic() - start < 3.0
    assert not robot.is_connected


def test_missed_deadline_holds_and_raises(runtime, connect):
    robot = connect(rpc_timeout_s=0.2)
    robot.send_action(action_from(robot.get_observation()))
    command_session = runtime.command_owner
    runtime.stall("Command", 2.0)
    start = time.monotonic()
    with pytest.raises(ConnectionError, match="deadline") as err:
        robot.send_action(action_from(robot.get_observation()))
    assert time.monotonic() - start < 1.5
    assert "holds the arm" in str(err.value)
    assert command_session in runtime.closed and not runtime.motion_enabled  # told to hold
    assert len(runtime.commands) == 1


def test_lost_session_holds_and_raises(runtime, connect):
    robot = connect()
    robot.send_action(action_from(robot.get_observation()))
    with runtime.lock:  # e.g. the runtime restarted its relay: the session is gone
        runtime.sessions.pop(runtime.command_owner)
    with pytest.raises(ConnectionError, match="missing or expired"):
        robot.send_action(action_from(robot.get_observation()))
    assert len(runtime.commands) == 1 and runtime.rejected == []


def test_lost_observation_session_is_reported(runtime, connect):
    robot = connect()
    with runtime.lock:
        observe_id = next(s for s, mode in runtime.opened if mode == pb.SESSION_MODE_OBSERVE)
        runtime.sessions.pop(observe_id)
    with pytest.raises(ConnectionError, match="missing or expired"):
        # the heartbeat thread or the Observe itself finds the session gone
        for _ in range(100):
            robot.get_observation()
            time.sleep(0.01)


def test_disconnect_closes_sessions_and_holds(runtime, connect):
    robot = connect()
    robot.send_action(action_from(robot.get_observation()))
    assert runtime.motion_enabled
    robot.disconnect()
    assert runtime.sessions == {} and runtime.command_owner is None and not runtime.motion_enabled
    assert len(runtime.closed) == 2
    heartbeats = runtime.heartbeats
    time.sleep(0.15)
    assert runtime.heartbeats == heartbeats  # the heartbeat thread stopped
    robot.disconnect()  # twice is fine
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    robot.connect()  # and it can connect again
    assert robot.get_observation()["joint_1.pos"] == pytest.approx(runtime.joints[0])
    assert math.isfinite(robot.send_action(action_from(robot.get_observation()))["joint_1.pos"])
