"""Plain helpers of the A1 follower tests (fixtures: `conftest.py`)."""

import time
from pathlib import Path

from lerobot_affordtraj.robots.affordtraj_a1 import AffordTrajA1Config


def make_config(endpoint: str, tmp_path: Path, **overrides) -> AffordTrajA1Config:
    kwargs = {
        "endpoint": endpoint,
        "calibration_dir": tmp_path / "calibration",
        "connect_timeout_s": 2.0,
        "rpc_timeout_s": 0.5,
        "heartbeat_period_s": 0.05,
    }
    kwargs.update(overrides)
    return AffordTrajA1Config(**kwargs)


def wait_for(predicate, timeout=30.0):
    """True as soon as `predicate()` holds; False after `timeout` s (a hang guard)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True
