"""Galaxea A1 follower (`--robot.type=affordtraj_a1`) over the A1 Runtime's gRPC service.

Importing this package registers the config only; `AffordTrajA1` (in `affordtraj_a1.py`, where LeRobot's
`make_robot_from_config` finds it) and its gRPC link are imported when a robot is built.
"""

from .config_affordtraj_a1 import AffordTrajA1Config

__all__ = ["AffordTrajA1Config"]
