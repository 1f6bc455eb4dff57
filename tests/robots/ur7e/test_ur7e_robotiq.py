"""Robotiq gripper driver against a fake URCap socket server speaking the ASCII protocol."""

import time

import pytest

from lerobot_affordtraj.robots.affordtraj_ur7e.robotiq import RobotiqGripper, RobotiqObjectStatus

from .fake_robotiq import FakeRobotiq


@pytest.fixture
def server():
    with FakeRobotiq() as fake:
        yield fake


def make_gripper(server, **kwargs) -> RobotiqGripper:
    kwargs.setdefault("timeout_s", 0.3)
    kwargs.setdefault("activation_timeout_s", 1.0)
    return RobotiqGripper(server.host, server.port, **kwargs)


def wait_until(predicate, timeout=30.0):  # a hang guard: returns as soon as it holds
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.01)


def test_connect_activates_an_inactive_gripper_and_sets_speed_force(server):
    gripper = make_gripper(server, speed=200, force=50)
    gripper.connect()
    try:
        assert server.variables["STA"] == 3
        assert "SET ACT 1" in server.commands
        assert server.variables["SPE"] == 200 and server.variables["FOR"] == 50
        # Activation waited for STA = 3 by polling; no position was commanded.
        assert any(c == "GET STA" for c in server.commands)
        assert not any("POS" in c and c.startswith("SET") for c in server.commands)
    finally:
        gripper.disconnect()


def test_active_gripper_is_not_reset_at_connect():
    with FakeRobotiq(active=True, position=120) as server:
        gripper = make_gripper(server)
        gripper.connect()
        try:
            assert not any(c.startswith("SET ACT") for c in server.commands)
            assert gripper.position() == pytest.approx(120 / 255)
        finally:
            gripper.disconnect()


def test_inactive_gripper_without_activation_is_an_error(server):
    gripper = make_gripper(server)
    with pytest.raises(ConnectionError, match="not activated"):
        gripper.connect(activate=False)
    assert not gripper.is_connected


def test_activation_timeout():
    with FakeRobotiq(activation_s=10.0) as server:
        gripper = make_gripper(server, activation_timeout_s=0.2)
        with pytest.raises(TimeoutError, match="did not finish activating"):
            gripper.connect()
        assert not gripper.is_connected


def test_move_and_read_back_positions(server):
    gripper = make_gripper(server)
    gripper.connect()
    try:
        assert gripper.move(0.5) == 128
        assert server.commands[-1] == "SET POS 128 GTO 1"
        wait_until(lambda: gripper.object_status() == RobotiqObjectStatus.AT_POSITION)
        assert gripper.position() == pytest.approx(128 / 255)
        gripper.move(1.0)
        wait_until(lambda: gripper.position() == 1.0)
        assert server.measured() == 255
    finally:
        gripper.disconnect()


def test_normalised_mapping_is_configurable_and_clipped(server):
    gripper = make_gripper(server, open_raw=10, closed_raw=230)
    assert gripper.to_raw(0.0) == 10
    assert gripper.to_raw(1.0) == 230
    assert gripper.to_raw(0.5) == 120
    assert gripper.to_raw(1.7) == 230 and gripper.to_raw(-3) == 10
    assert gripper.to_normalized(120) == pytest.approx(0.5)
    assert gripper.to_normalized(250) == 1.0 and gripper.to_normalized(0) == 0.0
    inverted = make_gripper(server, open_raw=255, closed_raw=0)
    assert inverted.to_raw(1.0) == 0 and inverted.to_normalized(255) == 0.0


def test_bad_settings_are_rejected(server):
    with pytest.raises(ValueError, match="force"):
        make_gripper(server, force=300)
    with pytest.raises(ValueError, match="differ"):
        make_gripper(server, open_raw=5, closed_raw=5)


def test_a_gripper_that_stops_answering_times_out(server):
    gripper = make_gripper(server, timeout_s=0.2)
    gripper.connect()
    server.mute()
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match="did not answer 'GET POS' within 0.2 s"):
        gripper.position()
    assert time.monotonic() - t0 < 1.0
    # The stream may be out of step now: the socket is closed and later calls say so.
    assert not gripper.is_connected
    with pytest.raises(ConnectionError, match="not connected"):
        gripper.move(0.2)


def test_unreachable_gripper():
    with FakeRobotiq() as server:
        host, port = server.host, server.port
    gripper = RobotiqGripper(host, port, timeout_s=0.3)
    with pytest.raises(ConnectionError, match="not reachable"):
        gripper.connect()


def test_unexpected_reply(server):
    gripper = make_gripper(server)
    gripper.connect()
    with pytest.raises(ConnectionError, match="answered"):
        gripper.get("NOPE")
    assert not gripper.is_connected
