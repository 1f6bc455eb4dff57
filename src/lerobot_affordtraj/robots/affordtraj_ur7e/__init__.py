"""UR7e follower (`--robot.type=affordtraj_ur7e`): ur_rtde servoJ streaming, a Robotiq gripper, cameras.

Importing this package registers the config only (light); LeRobot's `make_robot_from_config` finds the robot
class `AffordTrajUR7e` in the sibling module `affordtraj_ur7e`, and ur_rtde is imported when the robot
connects.
"""

from .config_affordtraj_ur7e import AffordTrajUR7eConfig

__all__ = ["AffordTrajUR7eConfig"]
