"""The per-task pose-prediction table from several `affordtraj-eval-pose` results (README / docs).

    python benchmarks/pose_table.py PushCube=docs/results/pose_eval/final/pushcube/pose_eval.json ...

Prints the markdown table of moving frames (model beside hold-last and constant velocity, the model's
entries in bold where it beats both), then each task, history and metric where it does not at every k.
"""

import argparse
import json
from pathlib import Path

from lerobot_affordtraj.pose_eval import FRAME_SETS, summary_table


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", nargs="+", help="TASK=path/to/pose_eval.json")
    parser.add_argument("--frames", default="moving", choices=FRAME_SETS)
    args = parser.parse_args()
    evaluations = {}
    for item in args.results:
        task, sep, path = item.partition("=")
        if not sep:
            parser.error(f"{item!r}: give TASK=path/to/pose_eval.json")
        evaluations[task] = json.loads(Path(path).read_text())
    table, misses = summary_table(evaluations, args.frames)
    print(table)
    print("Misses (the model does not beat both trivial predictors at every k):" if misses else "No misses.")
    for line in misses:
        print(f"* {line}")


if __name__ == "__main__":
    main()
