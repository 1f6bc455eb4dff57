"""Demonstrators. Scripted solutions (a `ScriptedSolution` per task, in `tasks/<task>.py`) run on
ManiSkill's end-effector controllers and read the simulator's ground-truth poses, so they generate
demonstrations and check tasks, never evaluate; `planned.py` wraps ManiSkill's own motion planner.
"""

from .scripted import ScriptedSolution, run_scripted_episode

__all__ = ["ScriptedSolution", "run_scripted_episode"]
