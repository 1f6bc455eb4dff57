import lerobot_affordtraj  # noqa: F401  (LeRobot imports the distribution name; this registers everything)
