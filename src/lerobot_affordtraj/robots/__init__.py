"""Real-arm followers for LeRobot (`--robot.type=affordtraj_a1`, `--robot.type=affordtraj_ur7e`).

One package per arm (`config_<arm>.py` + `<arm>.py`, where LeRobot's `make_robot_from_config` looks for the
class); `safety.py` holds the action checks every follower shares. SDKs are imported only when a robot
connects.
"""
