"""Scripted PokeCube-v1, PushCube-v1 and PickCube-v1 solutions on the `pd_ee_delta_pos` controller.

Each solution is a small phase machine that reads ground-truth poses from the simulator and returns
(4,) actions [dx dy dz gripper] in [-1, 1] (1 = 0.1 m of end-effector target motion; gripper -1 closes,
+1 opens). They work on a raw ManiSkill env (any obs_mode, one CPU env) and on `env.ManiSkillEnv`.

PokeCube-v1 (success: cube xy within 0.05 m of the goal, goal = cube start + (0.10, 0, 0), and the arm
static, |qvel| <= 0.2): grasp the peg near its tail, lift it 1.5 cm, line its head up behind the cube,
push the cube until its centre reaches the goal, then hold still (~57 steps). Grasping near the tail
matters: with the hand pointing down the Panda's TCP reaches only x ~ 0.17 m at table height, while
the goal lies up to x = 0.41 m; the peg (0.24 m) extends the reach.
"""

from dataclasses import dataclass, field

import numpy as np

#: pd_ee_delta_pos maps an action of 1 to 0.1 m (`pos_lower/pos_upper` of the Panda controller).
POS_SCALE = 0.1
OPEN, CLOSED = 1.0, -1.0


def _base(env):
    """The unwrapped ManiSkill env behind a raw ManiSkill env or a `ManiSkillEnv` adapter."""
    return getattr(env, "maniskill_env", None) or env.unwrapped


def _vec(x) -> np.ndarray:
    arr = x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)
    return arr.reshape(-1).astype(np.float64)


def move_action(tcp: np.ndarray, target: np.ndarray, gripper: float, max_step: float = 0.04) -> np.ndarray:
    """(4,) action moving the TCP (3,) toward `target` (3,) by at most `max_step` metres this step."""
    delta = np.asarray(target, dtype=np.float64) - tcp
    norm = np.linalg.norm(delta)
    if norm > max_step:
        delta *= max_step / norm
    return np.concatenate([np.clip(delta / POS_SCALE, -1.0, 1.0), [gripper]]).astype(np.float32)


@dataclass
class ScriptedSolution:
    """Base of the phase machines: `reset(env)` at each episode start, then `act(env)` every step."""

    phase: int = 0
    phase_steps: int = 0
    memory: dict = field(default_factory=dict)

    def reset(self, env) -> None:
        self.phase, self.phase_steps, self.memory = 0, 0, {}

    def next_phase(self) -> None:
        self.phase += 1
        self.phase_steps = 0

    def act(self, env) -> np.ndarray:
        action = self._act(_base(env))
        self.phase_steps += 1
        return action

    def _act(self, base) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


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
        tcp = _vec(base.agent.tcp.pose.p)
        peg_p = _vec(base.peg.pose.p)
        cube = _vec(base.cube.pose.p)
        goal = _vec(base.goal_region.pose.p)
        head = _vec(base.peg_head_pose.p)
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


@dataclass
class PushCubeSolution(ScriptedSolution):
    """PushCube-v1 (success: cube xy within 0.1 m of the goal, cube on the table): push with the closed gripper."""

    push_speed: float = 0.03

    def _act(self, base) -> np.ndarray:
        tcp = _vec(base.agent.tcp.pose.p)
        cube = _vec(base.obj.pose.p)
        goal = _vec(base.goal_region.pose.p)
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


@dataclass
class PickCubeSolution(ScriptedSolution):
    """PickCube-v1 (success: cube within 0.025 m of the goal and the arm static): grasp, carry, hold."""

    def _act(self, base) -> np.ndarray:
        tcp = _vec(base.agent.tcp.pose.p)
        cube = _vec(base.cube.pose.p)
        goal = _vec(base.goal_site.pose.p)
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


def run_scripted_episode(env, solution: ScriptedSolution, seed: int, max_steps: int = 100) -> dict:
    """Run one episode of `solution` from `env.reset(seed=seed)` until success or `max_steps`.

    `env` is a raw ManiSkill env (pd_ee_delta_pos, one CPU env, any obs_mode) or a `ManiSkillEnv`.
    Returns {"success": bool, "steps": int, "actions": (T, 4) float32}.
    """
    env.reset(seed=seed)
    solution.reset(env)
    actions = []
    for _ in range(max_steps):
        action = solution.act(env)
        actions.append(action)
        _, _, _, truncated, info = env.step(action)
        key = "is_success" if "is_success" in info else "success"
        if bool(np.asarray(info[key]).reshape(-1)[0]):
            return {"success": True, "steps": len(actions), "actions": np.stack(actions)}
        if bool(np.asarray(truncated).reshape(-1)[0]):
            break
    return {"success": False, "steps": len(actions), "actions": np.stack(actions)}
