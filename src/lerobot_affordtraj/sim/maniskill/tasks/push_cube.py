"""PushCube-v1: push the cube into the goal region, a fixed offset from the cube's start (target frame:
the cube's first-frame pose). Scripted demonstrator.
"""

from dataclasses import dataclass

import numpy as np

from ..solutions.scripted import CLOSED, ScriptedSolution, move_action, vec
from .spec import ManiSkillTaskSpec


@dataclass
class PushCubeSolution(ScriptedSolution):
    """PushCube-v1 (success: cube xy within 0.1 m of the goal, cube on the
    table): push with the closed gripper."""

    push_speed: float = 0.03

    def _act(self, base) -> np.ndarray:
        tcp = vec(base.agent.tcp.pose.p)
        cube = vec(base.obj.pose.p)
        goal = vec(base.goal_region.pose.p)
        half = float(base.cube_half_size)
        behind = np.array([cube[0] - half - 0.025, cube[1], 0.0])
        if self.phase == 0:  # above the point behind the cube
            target = behind + np.array([0.0, 0.0, 0.08])
            if np.linalg.norm(target - tcp) < 0.01 or self.phase_steps > 25:
                self.next_phase()
            return move_action(tcp, target, CLOSED, 0.06)
        if self.phase == 1:  # down to the table
            target = behind + np.array([0.0, 0.0, half])
            if np.linalg.norm(target - tcp) < 0.005 or self.phase_steps > 20:
                self.next_phase()
            return move_action(tcp, target, CLOSED, 0.04)
        if self.phase == 2:  # push along +x
            target = np.array([goal[0] - half - 0.01, cube[1], half])
            if cube[0] >= goal[0] - 0.02 or self.phase_steps > 40:
                self.next_phase()
            return move_action(tcp, target, CLOSED, self.push_speed)
        return np.array([0.0, 0.0, 0.0, CLOSED], dtype=np.float32)


SPEC = ManiSkillTaskSpec(
    env_id="PushCube-v1",
    description="Push the cube into the red and white goal region.",
    control_mode="pd_ee_delta_pos",
    robot_uids="panda",
    max_episode_steps=100,
    source_actor="obj",
    target_actor=None,
    cloud_actors=("obj", "goal_region"),
    expected_segmentation_ids={"obj": 18, "goal_region": 19},
    contact_event="push",
    paper_demo_count=30,
    scripted_solution=PushCubeSolution,
    table_order=5,
)
