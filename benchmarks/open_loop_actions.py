"""Open-loop action check: a trained policy on recorded demo frames, against the demos' own actions.

    .venv/bin/python benchmarks/open_loop_actions.py --policy <checkpoint>/pretrained_model \
        --repo_id local/stackcube --root <dataset root> --episodes 0 1

For each frame (in order, `reset()` at each episode start, one `predict_action_chunk` per frame, as
`select_action` does in an env) it compares the chunk's first action with the demo's action at that frame, and
prints the mean absolute error per action dimension (unnormalized units) for the policy and for two trivial
answers: the dataset's mean action, and the demo's previous action (hold the last action). A policy that does
not beat them on its own training demos has not fit them; on held-out demos it says how far it generalizes.
"""

import argparse

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--policy", required=True, help="a checkpoint's pretrained_model folder")
    parser.add_argument("--repo_id", required=True)
    parser.add_argument("--root", required=True)
    parser.add_argument("--episodes", type=int, nargs="+", default=[0])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    policy = AffordTrajPolicy.from_pretrained(args.policy)
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=args.policy)
    dataset = LeRobotDataset(args.repo_id, root=args.root, episodes=args.episodes)
    mean_action = np.asarray(dataset.meta.stats["action"]["mean"], dtype=np.float64)
    torch.manual_seed(args.seed)
    errors = {"policy": [], "mean action": [], "previous action": []}
    episode, previous = None, None
    for i in range(len(dataset)):
        item = dataset[i]
        if int(item["episode_index"]) != episode:
            episode, previous = int(item["episode_index"]), None
            policy.reset()
            pre.reset()
        demo = item["action"].numpy().astype(np.float64)
        batch = {k: (v.unsqueeze(0) if torch.is_tensor(v) else [v]) for k, v in item.items() if k != "action"}
        with torch.no_grad():
            action = post(policy.predict_action_chunk(pre(batch)))[0, 0].numpy().astype(np.float64)
        errors["policy"].append(np.abs(action - demo))
        errors["mean action"].append(np.abs(mean_action - demo))
        if previous is not None:
            errors["previous action"].append(np.abs(previous - demo))
        previous = demo
        if i % 50 == 0:
            print(f"frame {i + 1}/{len(dataset)}", flush=True)
    dims = len(mean_action)
    print(f"\n{args.repo_id} episodes {args.episodes}: mean |error| per action dim ({len(dataset)} frames)")
    print("| predictor | " + " | ".join(f"a[{d}]" for d in range(dims)) + " |")
    print("|---" * (dims + 1) + "|")
    for name, rows in errors.items():
        mae = np.mean(rows, axis=0)
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in mae) + " |")


if __name__ == "__main__":
    main()
