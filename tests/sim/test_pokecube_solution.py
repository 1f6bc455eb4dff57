"""The scripted PokeCube-v1 solution (end-effector controller, no motion planner) solves the task."""

import numpy as np
import pytest

pytest.importorskip("mani_skill")  # guard only: CI installs the [sim] extra, so these tests run there

import gymnasium as gym
import mani_skill.envs  # noqa: F401  (registers the ManiSkill gym ids)

from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv
from lerobot_affordtraj.sim.maniskill.solutions import run_scripted_episode
from lerobot_affordtraj.sim.maniskill.tasks.poke_cube import PokeCubeSolution


def test_pokecube_solution_succeeds_on_most_seeds():
    env = gym.make(
        "PokeCube-v1",
        obs_mode="state",
        control_mode="pd_ee_delta_pos",
        sim_backend="cpu",
        max_episode_steps=100,
    )
    try:
        results = [
            run_scripted_episode(env, PokeCubeSolution(), seed=seed, max_steps=100) for seed in range(10)
        ]
    finally:
        env.close()
    successes = sum(r["success"] for r in results)
    print(f"PokeCube-v1 scripted solution: {successes}/10 successes, steps {[r['steps'] for r in results]}")
    assert successes >= 8
    for r in results:
        assert r["actions"].shape == (r["steps"], 4) and np.abs(r["actions"]).max() <= 1


def test_pokecube_solution_through_the_adapter_terminates_at_success():
    env = ManiSkillEnv("PokeCube-v1", num_points=128, camera_size=128)
    try:
        result = run_scripted_episode(env, PokeCubeSolution(), seed=10_000, max_steps=env._max_episode_steps)
        assert result["success"] and result["steps"] < env._max_episode_steps
    finally:
        env.close()
