"""Synthetic end-to-end run: dataset -> `lerobot-train` (real CLI) -> reload -> held-out action error.

A fast example that needs no simulator. It exercises everything a user
touches (LeRobotDataset v3, `lerobot-train --policy.type=affordtraj`, the saved checkpoint restored by
`--policy.path`-style loading) on the synthetic sliding-box task, and compares conditionings on the
same data and held-out episodes: the error of the first predicted action against the demonstrated one.

    .venv/bin/python examples/synthetic_quickstart.py [--steps 600] [--conditioning full dp3] [--out DIR]
"""

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

from lerobot_affordtraj.synthetic import make_synthetic_dataset

BIN = Path(sys.executable).parent


def train(dataset, conditioning: str, steps: int, out: Path) -> Path:
    cmd = [
        str(BIN / "lerobot-train"),
        "--policy.type=affordtraj",
        "--policy.preset=small",
        f"--policy.conditioning={conditioning}",
        f"--dataset.repo_id={dataset.repo_id}",
        f"--dataset.root={dataset.root}",
        f"--steps={steps}",
        # LeRobot-style warm-up of 500 steps would leave a short run at a tiny learning rate.
        f"--policy.scheduler_warmup_steps={min(500, steps // 10)}",
        "--batch_size=32",
        "--num_workers=1",
        f"--save_freq={steps}",
        "--log_freq=50",
        f"--output_dir={out}",
    ]
    print("$", " ".join(cmd), flush=True)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}
    subprocess.run(cmd, check=True, env=env)
    return out / "checkpoints" / f"{steps:06d}" / "pretrained_model"


@torch.no_grad()
def held_out_error(checkpoint: Path, dataset) -> tuple[float, float]:
    """Mean and 95% half-width of the L2 error (m) of the first action of each predicted chunk."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

    policy = AffordTrajPolicy.from_pretrained(checkpoint, strict=True)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(dataset.repo_id, root=dataset.root)  # read mode
    errors = []
    gen = torch.Generator().manual_seed(0)
    for ep in range(dataset.meta.total_episodes):
        policy.reset()
        start = int(dataset.meta.episodes["dataset_from_index"][ep])
        end = int(dataset.meta.episodes["dataset_to_index"][ep])
        for i in range(start, end):
            item = dataset[i]
            obs = {k: v for k, v in item.items() if k.startswith("observation.")}
            noise = torch.randn(1, policy.config.horizon, 4, generator=gen)
            chunk = policy.predict_action_chunk(pre(obs), noise=noise)
            first = post(chunk[:, 0])[0]
            errors.append(float(torch.linalg.norm(first[:3] - item["action"][:3])))
    mean = sum(errors) / len(errors)
    std = math.sqrt(sum((e - mean) ** 2 for e in errors) / max(len(errors) - 1, 1))
    return mean, 1.96 * std / math.sqrt(len(errors))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--conditioning", nargs="+", default=["full", "dp3"])
    parser.add_argument("--out", type=Path, default=Path("outputs/synthetic_quickstart"))
    args = parser.parse_args()
    run_dir = args.out / time.strftime("%Y%m%d-%H%M%S")
    t0 = time.time()
    train_ds = make_synthetic_dataset(run_dir / "data_train", "local/synthetic_train", 20, 30, 128, seed=0)
    test_ds = make_synthetic_dataset(run_dir / "data_test", "local/synthetic_test", 5, 30, 128, seed=1)
    results = {}
    for cond in args.conditioning:
        ckpt = train(train_ds, cond, args.steps, run_dir / f"train_{cond}")
        results[cond] = held_out_error(ckpt, test_ds)
        print(f"[{cond}] checkpoint: {ckpt}")
    print(
        f"\n== held-out first-action error, {test_ds.meta.total_frames} frames of 5 unseen episodes "
        f"({args.steps} training steps, small preset) =="
    )
    for cond, (mean, half) in results.items():
        print(f"conditioning={cond:8s} action error {mean * 1000:6.2f} mm +/- {half * 1000:.2f} (95% CI)")
    print(f"wall time {time.time() - t0:.0f} s; outputs in {run_dir}")


if __name__ == "__main__":
    main()
