"""ManiSkill3 adapter: task specs, the shared observation function, the `maniskill` env type, solutions.

Light: importing this package (or `config`, which LeRobot's CLIs import through the plugin) does not
import mani_skill or sapien; `env.ManiSkillEnv` imports them when it builds a simulator.
"""
