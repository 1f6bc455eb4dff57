"""PickCube-v1: grasp the cube, carry it to a random 3-D goal (hidden from the cameras: the target
frame is the goal site's pose, its position also in the state). Scripted demonstrator.
"""

from dataclasses import dataclass

import numpy as np

from ..solutions.scripted import CLOSED, OPEN, ScriptedSolution, move_action, vec
from .spec import ManiSkillTaskSpec


@dataclass
class PickCubeSolution(ScriptedSolution):
    """PickCube-v1 (success: cube within 0.025 m of the goal and the arm static): grasp, carry, hold."""

    def _act(self, base) -> np.ndarray:
        tcp = vec(base.agent.tcp.pose.p)
        cube = vec(base.cube.pose.p)
        goal = vec(base.goal_site.pose.p)
        if self.phase == 0:  # above the cube
            target = cube + np.array([0.0, 0.0, 0.08])
            if np.linalg.norm(target - tcp) < 0.01 or self.phase_steps > 25:
                self.next_phase()
            return move_action(tcp, target, OPEN, 0.06)
        if self.phase == 1:  # down to its centre
            if np.linalg.norm(cube - tcp) < 0.004 or self.phase_steps > 20:
                self.next_phase()
            return move_action(tcp, cube, OPEN, 0.04)
        if self.phase == 2:  # close
            if self.phase_steps >= 5:
                self.next_phase()
            return move_action(tcp, cube, CLOSED)
        if self.phase == 3:  # carry the cube to the goal
            if np.linalg.norm(goal - cube) < 0.005 or self.phase_steps > 40:
                self.next_phase()
            return move_action(tcp, tcp + (goal - cube), CLOSED, 0.04)
        return move_action(tcp, tcp + 0.5 * (goal - cube), CLOSED, 0.005)


SPEC = ManiSkillTaskSpec(
    env_id="PickCube-v1",
    description="Pick up the red cube and move it to the goal position.",
    control_mode="pd_ee_delta_pos",
    robot_uids="panda",
    max_episode_steps=100,
    source_actor="cube",
    target_actor="goal_site",
    cloud_actors=("cube",),
    expected_segmentation_ids={"cube": 18, "goal_site": 19},
    extra_state_keys=("goal_pos",),
    extra_state_names=("goal_x", "goal_y", "goal_z"),
    contact_event="grasp",
    paper_demo_count=30,
    scripted_solution=PickCubeSolution,
    table_order=0,
)
