"""Where a checkpoint's action diffusion loses the demos: its x0 estimate per noise level, training windows.

    .venv/bin/python benchmarks/denoising_check.py --policy <checkpoint>/pretrained_model \
        --repo_id local/stackcube --root <dataset root>

Draws `--samples` training windows as `lerobot-train` does (the config's delta timestamps, the saved
preprocessor), noises their action sequences to diffusion step t, and prints, per t, the mean absolute error
of the model's one-shot clean-sequence estimate x0 (from its epsilon or sample output) at the current step,
per action dimension, in normalized units; then the error of the full DDIM sample, and of the batch's mean
action (the trivial answer). An x0 estimate at high noise worse than the mean action means sampling starts
from a wrong place that the few remaining steps do not recover.
"""

import argparse

import torch
from lerobot.datasets.factory import resolve_delta_timestamps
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
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    policy = AffordTrajPolicy.from_pretrained(args.policy)
    policy.eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=args.policy)
    meta = LeRobotDataset(args.repo_id, root=args.root).meta
    dataset = LeRobotDataset(
        args.repo_id, root=args.root, delta_timestamps=resolve_delta_timestamps(policy.config, meta)
    )
    torch.manual_seed(args.seed)
    items = [dataset[i] for i in torch.randperm(len(dataset))[: args.samples].tolist()]
    batch = {k: torch.stack([it[k] for it in items]) for k in items[0] if torch.is_tensor(items[0][k])}
    batch["task"] = [it["task"] for it in items]
    batch = pre(batch)
    model, now = policy.model, policy.config.n_obs_steps - 1
    actions = batch["action"]

    def mae(x: torch.Tensor) -> str:
        return " / ".join(f"{v:.3f}" for v in (x - actions[:, now]).abs().mean(0).tolist())

    print(f"{args.policy} ({policy.config.prediction_type}), {len(items)} training windows, normalized units")
    print("| estimate | MAE per action dim |\n|---|---|")
    with torch.no_grad():
        cond = model.encode_observations(batch)
        for t in (10, 30, 60, 90):
            steps = torch.full((len(items),), t, dtype=torch.long)
            noise = torch.randn_like(actions)
            noisy = model.noise_scheduler.add_noise(actions, noise, steps)
            out = model.unet(noisy, steps, global_cond=cond)
            if policy.config.prediction_type == "epsilon":
                alpha_bar = model.noise_scheduler.alphas_cumprod[t]
                out = (noisy - (1 - alpha_bar).sqrt() * out) / alpha_bar.sqrt()
            print(f"| one-shot x0 at t={t} | {mae(out[:, now])} |")
        sampled, _ = model.generate_actions_and_trajectory(batch)
    print(f"| DDIM sample ({policy.config.num_inference_steps} steps) | {mae(sampled[:, 0])} |")
    print(f"| batch mean action | {mae(actions[:, now].mean(0, keepdim=True))} |")


if __name__ == "__main__":
    main()
