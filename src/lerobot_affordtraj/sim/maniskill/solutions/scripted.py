"""The base of the scripted solutions on the `pd_ee_delta_pos` controller (each lives in its task's file,
`tasks/<task>.py`) and the loop that runs one.

Each solution is a small phase machine that reads ground-truth poses from the simulator and returns
(4,) actions [dx dy dz gripper] in [-1, 1] (1 = 0.1 m of end-effector target motion; gripper -1 closes,
+1 opens). They work on a raw ManiSkill env (any obs_mode, one CPU env) and on `env.ManiSkillEnv`.
"""

from dataclasses import dataclass, field

import numpy as np

#: pd_ee_delta_pos maps an action of 1 to 0.1 m (`pos_lower/pos_upper` of the Panda controller).
POS_SCALE = 0.1
OPEN, CLOSED = 1.0, -1.0


def _base(env):
    """The unwrapped ManiSkill env behind a raw ManiSkill env or a `ManiSkillEnv` adapter."""
    return getattr(env, "maniskill_env", None) or env.unwrapped


def vec(x) -> np.ndarray:
    """A simulator tensor or array as a flat float64 array."""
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
