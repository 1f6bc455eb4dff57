"""Fixtures of the A1 tests: a fake A1 Runtime behind a real gRPC server on a unix socket, and connected
followers."""

import shutil
import tempfile

import pytest

from lerobot_affordtraj.robots.affordtraj_a1.affordtraj_a1 import AffordTrajA1

from .a1_helpers import make_config
from .fake_runtime import FakeA1Runtime, FakeA1Server


@pytest.fixture
def socket_path(tmp_path):
    """A unix socket path short enough for AF_UNIX (and the protocol package's 100-byte rule)."""
    path = tmp_path / "a1.sock"
    if len(str(path).encode()) <= 100:
        yield str(path)
        return
    short = tempfile.mkdtemp(dir="/tmp", prefix="a1-")
    yield f"{short}/a1.sock"
    shutil.rmtree(short, ignore_errors=True)


@pytest.fixture
def runtime():
    # Generous session timeouts so that a slow shared CPU never expires a session mid-test; the tests about
    # expiry build their own runtime with the stock (or shorter) timeouts.
    return FakeA1Runtime(lease_timeout_s=5.0, command_timeout_s=3.0)


@pytest.fixture
def server(runtime, socket_path):
    srv = FakeA1Server(runtime, socket_path)
    yield srv
    srv.stop()


@pytest.fixture
def connect(server, tmp_path):
    """connect(**config overrides) -> a connected follower, disconnected at teardown."""
    robots = []

    def _connect(**overrides):
        robot = AffordTrajA1(make_config(server.endpoint, tmp_path, **overrides))
        robot.connect()
        robots.append(robot)
        return robot

    yield _connect
    for robot in robots:
        robot.disconnect()
