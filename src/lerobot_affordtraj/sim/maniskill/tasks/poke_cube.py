"""PokeCube-v1: grasp the peg and poke the cube with its head into the goal region (target frame: the
cube's first-frame pose; the contact is where the peg's head first touches the cube). Scripted demonstrator.

Success: cube xy within 0.05 m of the goal (the cube's start + (0.10, 0, 0)) and the arm static. The
solution grasps the peg near its tail, lifts it 1.5 cm, lines its head up behind the cube, pushes until
the cube's centre reaches the goal, then holds still. Near the tail because with the hand pointing down
the Panda's TCP reaches only x ~ 0.17 m at table height while the goal lies up to x = 0.41 m; the peg
(0.24 m) extends the reach.
"""

from dataclasses import dataclass

import numpy as np

from ..solutions.scripted import CLOSED, OPEN, ScriptedSolution, move_action, vec
from .spec import ManiSkillTaskSpec


@dataclass
class PokeCubeSolution(ScriptedSolution):
    """PokeCube-v1: grasp the peg, push the cube with the peg's head into the goal region, hold still.

    Args:
        grasp_offset: Grasp point behind the peg's centre along its axis, metres.
        carry_height: Peg centre height while carrying and pushing, metres (the peg half width is 0.025).
        push_speed: End-effector speed while pushing, metres per control step.
    """

    grasp_offset: float = 0.09
    carry_height: float = 0.04
    push_speed: float = 0.025

    def _act(self, base) -> np.ndarray:
        tcp = vec(base.agent.tcp.pose.p)
        peg_p = vec(base.peg.pose.p)
        cube = vec(base.cube.pose.p)
        goal = vec(base.goal_region.pose.p)
        head = vec(base.peg_head_pose.p)
        cube_half = float(base.cube_half_size)
        if self.phase == 0:  # above the grasp point
            grasp = peg_p + np.array([-self.grasp_offset, 0.0, 0.0])
            self.memory["grasp"] = grasp
            target = np.array([grasp[0], grasp[1], 0.10])
            if np.linalg.norm(target - tcp) < 0.01 or self.phase_steps > 25:
                self.next_phase()
            return move_action(tcp, target, OPEN, 0.06)
        grasp = self.memory["grasp"]
        if self.phase == 1:  # down to the peg's centre height
            target = np.array([grasp[0], grasp[1], peg_p[2]])
            if np.linalg.norm(target - tcp) < 0.004 or self.phase_steps > 20:
                self.next_phase()
            return move_action(tcp, target, OPEN, 0.04)
        if self.phase == 2:  # close the gripper in place
            if self.phase_steps >= 5:
                self.next_phase()
            return move_action(tcp, np.array([grasp[0], grasp[1], peg_p[2]]), CLOSED)
        if self.phase == 3:  # lift the peg clear of the table
            target = np.array([tcp[0], tcp[1], tcp[2] + (self.carry_height - peg_p[2])])
            if abs(peg_p[2] - self.carry_height) < 0.003 or self.phase_steps > 10:
                self.next_phase()
            return move_action(tcp, target, CLOSED, 0.02)
        # From here on, steer the peg head: the TCP moves by the head's error (the grasp is rigid).
        if self.phase == 4:  # head behind the cube, on its line
            want = np.array([cube[0] - cube_half - 0.03, cube[1], head[2] + (self.carry_height - peg_p[2])])
            if np.linalg.norm((want - head)[:2]) < 0.004 or self.phase_steps > 30:
                self.next_phase()
            return move_action(tcp, tcp + (want - head), CLOSED, 0.04)
        if self.phase == 5:  # push until the cube's centre is at the goal
            want = np.array([goal[0] - cube_half, cube[1], head[2] + (self.carry_height - peg_p[2])])
            if cube[0] >= goal[0] - 0.01 or head[0] >= want[0] - 0.002 or self.phase_steps > 40:
                self.next_phase()
            return move_action(tcp, tcp + (want - head), CLOSED, self.push_speed)
        # Hold still (zero arm motion) until the arm is static: success.
        return np.array([0.0, 0.0, 0.0, CLOSED], dtype=np.float32)


SPEC = ManiSkillTaskSpec(
    env_id="PokeCube-v1",
    description="Grasp the peg and poke the cube with it into the red and white goal region.",
    control_mode="pd_ee_delta_pos",
    robot_uids="panda",
    max_episode_steps=100,
    source_actor="cube",
    target_actor=None,
    cloud_actors=("cube", "peg", "goal_region"),
    expected_segmentation_ids={"cube": 18, "peg": 19, "goal_region": 20},
    contact_event="poke",
    tool_actor="peg",
    paper_demo_count=30,
    scripted_solution=PokeCubeSolution,
    table_order=4,
)
