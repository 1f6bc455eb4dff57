"""Step and reset time of the ManiSkill3 adapter (`env.ManiSkillEnv`), point-cloud observations, one CPU env.

    .venv/bin/python benchmarks/bench_maniskill_env.py [--steps 30] [--tasks PushCube-v1 PokeCube-v1]

Per task: env creation, reset (median of 3) and step (median of `--steps`, random actions) of the
adapter, split into the simulator + rendering + ManiSkill's cloud (`raw step`) and our frame
processing (`frame`: filter, crop, FPS to 512 points, poses). PushCube is also timed with perception on
(RGB-D images sliced from the same cloud). Prints numbers, asserts nothing.
"""

import argparse
import statistics
import time

import numpy as np

from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv
from lerobot_affordtraj.sim.maniskill.tasks import TASKS


def median_ms(samples: list[float]) -> float:
    return statistics.median(samples) * 1e3


def bench(task: str, steps: int, perception: bool = False) -> dict:
    t = time.perf_counter()
    env = ManiSkillEnv(task, perception=perception)
    make_s = time.perf_counter() - t
    try:
        resets = []
        for seed in range(3):
            t = time.perf_counter()
            env.reset(seed=seed)
            resets.append(time.perf_counter() - t)
        rng = np.random.default_rng(0)
        step_s, raw_s, frame_s = [], [], []
        for _ in range(steps):
            action = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            t = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            step_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            env._env.step(action[None])  # the raw ManiSkill step alone (keeps the episode going)
            raw_s.append(time.perf_counter() - t)
            env._elapsed += 1
            t = time.perf_counter()
            env._frame()
            frame_s.append(time.perf_counter() - t)
            if terminated or truncated:
                env.reset(seed=99)
    finally:
        env.close()
    return {
        "make_s": make_s,
        "reset_ms": median_ms(resets),
        "step_ms": median_ms(step_s),
        "raw_step_ms": median_ms(raw_s),
        "frame_ms": median_ms(frame_s),
    }


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--tasks", nargs="*", default=sorted(TASKS))
    args = parser.parse_args()
    runs = [(task, False) for task in args.tasks]
    if "PushCube-v1" in args.tasks:
        runs.append(("PushCube-v1", True))
    print(
        f"{'task':<22} {'robot':<15} {'perc':<5} {'make s':>7} {'reset ms':>9} {'step ms':>8} "
        f"{'raw ms':>7} {'frame ms':>9}"
    )
    for task, perception in runs:
        r = bench(task, args.steps, perception)
        print(
            f"{task:<22} {TASKS[task].robot_uids:<15} {'on' if perception else 'off':<5} {r['make_s']:>7.1f} "
            f"{r['reset_ms']:>9.0f} {r['step_ms']:>8.0f} {r['raw_step_ms']:>7.0f} {r['frame_ms']:>9.1f}"
        )


if __name__ == "__main__":
    main()
