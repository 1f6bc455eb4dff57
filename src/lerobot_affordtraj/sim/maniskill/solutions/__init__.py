"""Scripted solutions on ManiSkill's end-effector controllers (no motion planner, no mplib).

They read the simulator's ground-truth poses, so they are for generating demonstrations and for
checking tasks, not for evaluation.
"""

from .scripted import (
    PickCubeSolution,
    PokeCubeSolution,
    PushCubeSolution,
    ScriptedSolution,
    run_scripted_episode,
)

__all__ = [
    "SOLUTIONS",
    "PickCubeSolution",
    "PokeCubeSolution",
    "PushCubeSolution",
    "ScriptedSolution",
    "run_scripted_episode",
]

SOLUTIONS = {
    "PickCube-v1": PickCubeSolution,
    "PokeCube-v1": PokeCubeSolution,
    "PushCube-v1": PushCubeSolution,
}
