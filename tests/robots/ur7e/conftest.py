"""Fixtures of the UR7e tests: a fake controller speaking RTDE (a spawned process), a fake Robotiq URCap
server, an autospec of ur_rtde's control interface, and followers built on them."""

import datetime
from unittest.mock import create_autospec

import pytest
import rtde_control

from lerobot_affordtraj.robots.affordtraj_ur7e import AffordTrajUR7eConfig
from lerobot_affordtraj.robots.affordtraj_ur7e.affordtraj_ur7e import AffordTrajUR7e, rtde_driver_from_config

from .fake_robotiq import FakeRobotiq
from .fake_rtde_server import FakeRTDEServer
from .ur7e_helpers import Q0


@pytest.fixture(scope="module")
def controller():
    with FakeRTDEServer(q0=Q0) as fake:
        yield fake


@pytest.fixture
def fake_ur(controller):
    controller.set_q(Q0)
    controller.set_protective_stop(False)
    controller.freeze(False)
    yield controller
    controller.set_protective_stop(False)
    controller.freeze(False)


@pytest.fixture
def gripper_server():
    with FakeRobotiq(active=True, position=51) as fake:
        yield fake


@pytest.fixture
def control():
    mock = create_autospec(rtde_control.RTDEControlInterface, instance=True)
    for name in ("servoJ", "servoStop", "setWatchdog", "kickWatchdog"):
        getattr(mock, name).return_value = True
    mock.initPeriod.return_value = datetime.timedelta(
        seconds=42.0
    )  # what ur_rtde returns: a steady-clock time
    return mock


@pytest.fixture
def make_robot(tmp_path, fake_ur, gripper_server, control):
    robots = []
    factory_calls = []

    def build(server=None, **overrides):
        server = server or fake_ur
        kwargs = {
            "robot_ip": server.host,
            "gripper_ip": gripper_server.host,
            "gripper_port": gripper_server.port,
            "calibration_dir": tmp_path,
            "receive_frequency": 125.0,  # light on the shared CPUs
            # Generous limits: a loaded machine (CI beside a training run) takes over 1 s for one cycle.
            # The tests of each limit set their own small value and provoke it.
            "state_timeout_s": 10.0,
            "cycle_deadline_s": 10.0,
            "gripper_timeout_s": 10.0,
        }
        kwargs.update(overrides)
        cfg = AffordTrajUR7eConfig(**kwargs)

        def control_factory(host, frequency, external):
            factory_calls.append((host, frequency, external))
            return control

        robot = AffordTrajUR7e(cfg, driver=rtde_driver_from_config(cfg, control_factory=control_factory))
        robot.factory_calls = factory_calls
        robots.append(robot)
        return robot

    yield build
    for robot in robots:
        robot.disconnect()
