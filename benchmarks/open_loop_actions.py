"""Open-loop generalisation check of a checkpoint's action model (`lerobot_affordtraj.action_check`).

    .venv/bin/python benchmarks/open_loop_actions.py --policy <train dir>/checkpoints/last/pretrained_model \
        --held_out_root <held-out demos> [--train_root <training demos>] [--repo_id local/pickcube] \
        [--train_episodes 0 1 2] [--held_out_episodes 0 1 2]

Held-out demos come from a seed pool training never saw and no evaluation uses, e.g.
`affordtraj-maniskill-demos --task=PickCube-v1 --num_demos=10 --seed=7000 --root=<held-out demos>`.
Prints, per action dimension, the mean |error| of the whole executed chunk on the training and the held-out
demos beside the mean action and the previous action held, and how much the chunk changes when the point
cloud or the state is swapped for another episode's. The training demos default to the dataset root in the
checkpoint's `train_config.json`. Refused before any model call: held-out demos sharing a seed with the
training demos or on an evaluation seed (>= 150000), and a dataset whose features differ from the
checkpoint's.
"""

import argparse
import sys

from lerobot_affordtraj.action_check import markdown, run_check, training_root


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--policy", required=True, help="a checkpoint's pretrained_model folder")
    parser.add_argument("--held_out_root", required=True, help="held-out demos (another seed pool)")
    parser.add_argument("--train_root", help="the training demos (default: from train_config.json)")
    parser.add_argument("--repo_id", default="local/demos", help="repo id of the local datasets")
    parser.add_argument("--train_episodes", type=int, nargs="+", help="default: all")
    parser.add_argument("--held_out_episodes", type=int, nargs="+", help="default: all")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fixed initial diffusion noise")
    args = parser.parse_args()
    train = args.train_root or training_root(args.policy)
    if train is None:
        parser.error(f"{args.policy}/train_config.json names no dataset root: pass --train_root.")
    try:
        results = run_check(
            args.policy,
            train,
            args.held_out_root,
            args.repo_id,
            args.train_episodes,
            args.held_out_episodes,
            args.seed,
        )
    except ValueError as err:
        sys.exit(f"open_loop_actions: {err}")
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    names = LeRobotDatasetMetadata(args.repo_id, root=train).features["action"]["names"]
    print(f"{args.policy}\ntraining demos {train}, held-out demos {args.held_out_root}\n")
    print(markdown(results, list(names)))


if __name__ == "__main__":
    main()
