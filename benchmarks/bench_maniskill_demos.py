"""Demo generation and conversion time per episode, per task (prints numbers, asserts nothing).

    .venv/bin/python benchmarks/bench_maniskill_demos.py [--demos 3]

For each of the six tasks: seconds per episode simulating (the scripted solution, or the replay of a
motion-planned demo, in the eval control mode with point-cloud + RGB-D observations) and seconds per
episode labelling and writing the LeRobotDataset + memory dataset, success count, mean length; for the
motion-planned tasks also the planner's and the conversion's success and their seconds per planned demo.
Env step time with point-cloud observations: benchmarks/bench_maniskill_env.py.
"""

import argparse
import tempfile
import time
from pathlib import Path

from lerobot_affordtraj.sim.maniskill.demos import generate_demos
from lerobot_affordtraj.sim.maniskill.tasks import ALL_TASKS


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--demos", type=int, default=3)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in ALL_TASKS:
            t0 = time.perf_counter()
            r = generate_demos(task, Path(tmp) / task, num_demos=args.demos)
            wall = time.perf_counter() - t0
            rows.append(
                f"{task:22s} {r.succeeded}/{r.attempted} ok, mean length {r.mean_length:5.1f} steps, "
                f"simulate {r.seconds_per_episode:5.2f} s/episode, label+write {r.seconds_writing:5.2f} "
                f"s/episode, wall {wall:5.1f} s (incl. env creation and finalize)"
            )
            if r.planner:
                planned = int(r.planner["planner"].split("/")[0])
                rows.append(
                    f"{'':22s} planner {r.planner['planner']} seeds ok, conversion "
                    f"{r.planner['conversion']}, plan+convert "
                    f"{r.planner['seconds_plan_and_convert'] / max(planned, 1):5.2f} s per planned demo"
                )
    print("\n".join(rows))


if __name__ == "__main__":
    main()
