"""Policy-core benchmark: parameter counts, train-step time and action-chunk latency, side by side with
LeRobot's in-tree `diffusion` policy at the same U-Net size. Prints numbers; asserts nothing.

    .venv/bin/python benchmarks/bench_policy.py [--repeats 5] [--device cpu]

Feature sizes mimic the ManiSkill3 setup: 512-point clouds, state 16 (qpos 9 + TCP pose 7), action 4
(pd_ee_delta_pos + gripper), H = 4. The `full` policy's training step includes the pose-trajectory model's
loss and its chunk latency the pose model's 50-step DDIM (both models live in the policy); `dp3`'s train
step is timed beside it. LeRobot's diffusion policy needs an image or an environment state; it gets a
64-dim environment state (the width of our point feature), so the comparison isolates what the affordtraj
encoders (DP3 point encoder, MLPs, trajectory Transformer) add to the shared U-Net. Timings interleave the
policies in one run (this machine is noisy) and report medians.
"""

import argparse
import statistics
import time

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
from lerobot_affordtraj.constants import (
    ACTION,
    OBS_CONTACT_POINT,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_TARGET_POSE,
)
from lerobot_affordtraj.geometry.se3 import quat_canonical
from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

N_POINTS, STATE_DIM, ACTION_DIM, H, ENV_DIM = 512, 16, 4, 4, 64


def affordtraj_policy(
    preset: str, conditioning: str = "full", device: str = "cpu", **overrides
) -> AffordTrajPolicy:
    cfg = AffordTrajConfig(preset=preset, conditioning=conditioning, device=device, **overrides)
    cfg.input_features = {
        OBS_POINTCLOUD: PolicyFeature(FeatureType.STATE, (N_POINTS, 6)),
        OBS_STATE: PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
        OBS_CONTACT_POINT: PolicyFeature(FeatureType.STATE, (3,)),
        OBS_OBJECT_POSE: PolicyFeature(FeatureType.STATE, (7,)),
        OBS_TARGET_POSE: PolicyFeature(FeatureType.STATE, (7,)),
        OBS_OBJECT_POSE_TRAJECTORY: PolicyFeature(FeatureType.STATE, (H, 7)),
    }
    cfg.output_features = {ACTION: PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}
    policy = AffordTrajPolicy(cfg)
    if policy.model.pose_model is not None:  # no dataset stats here: say the normalized unit is 0.5 m
        policy.model.pose_model.metres_per_unit.fill_(0.5)
    return policy.to(device)


def diffusion_policy(down_dims, step_embed: int, device: str = "cpu") -> DiffusionPolicy:
    cfg = DiffusionConfig(
        down_dims=down_dims,
        diffusion_step_embed_dim=step_embed,
        horizon=16,
        n_action_steps=8,
        n_obs_steps=2,
        noise_scheduler_type="DDIM",
        num_inference_steps=10,
        device=device,
    )
    cfg.input_features = {
        OBS_STATE: PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
        "observation.environment_state": PolicyFeature(FeatureType.ENV, (ENV_DIM,)),
    }
    cfg.output_features = {ACTION: PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}
    return DiffusionPolicy(cfg).to(device)


def random_poses(*shape) -> torch.Tensor:
    q = quat_canonical(torch.nn.functional.normalize(torch.randn(*shape, 4), dim=-1))
    return torch.cat([torch.rand(*shape, 3) * 2 - 1, q], dim=-1)


def train_batch(kind: str, b: int, device: str) -> dict:
    batch = {
        OBS_STATE: torch.rand(b, 2, STATE_DIM) * 2 - 1,
        ACTION: torch.rand(b, 16, ACTION_DIM) * 2 - 1,
        "action_is_pad": torch.zeros(b, 16, dtype=torch.bool),
    }
    if kind == "affordtraj":
        batch[OBS_POINTCLOUD] = torch.rand(b, 2, N_POINTS, 6) * 2 - 1
        batch[OBS_CONTACT_POINT] = torch.rand(b, 2, 3) * 2 - 1
        batch[OBS_OBJECT_POSE] = random_poses(b, 2)
        batch[OBS_TARGET_POSE] = random_poses(b, 2)
        batch[OBS_OBJECT_POSE_TRAJECTORY] = random_poses(b, 2, H)
    else:
        batch["observation.environment_state"] = torch.rand(b, 2, ENV_DIM) * 2 - 1
    return {k: v.to(device) for k, v in batch.items()}


def obs_step(kind: str, device: str) -> dict:
    return {k: v[:, -1] for k, v in train_batch(kind, 1, device).items() if k.startswith("observation.")}


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def time_train_step(policy, kind: str, b: int, device: str):
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)
    batch = train_batch(kind, b, device)
    policy.train()

    def run():
        sync(device)
        t = time.perf_counter()
        opt.zero_grad()
        loss, _ = policy.forward(batch)
        loss.backward()
        opt.step()
        sync(device)
        return time.perf_counter() - t

    return run


def time_chunk(policy, kind: str, device: str):
    obs = obs_step(kind, device)

    def run():
        policy.reset()
        sync(device)
        t = time.perf_counter()
        with torch.no_grad():
            policy.select_action(dict(obs))  # predicts a 16-step chunk, returns the first of 8 actions
        sync(device)
        return time.perf_counter() - t

    return run


def interleaved(runs: dict, repeats: int, warmup: int = 1) -> dict:
    for fn in runs.values():
        for _ in range(warmup):
            fn()
    samples = {name: [] for name in runs}
    for _ in range(repeats):
        for name, fn in runs.items():
            samples[name].append(fn())
    return {name: statistics.median(v) for name, v in samples.items()}


def count(policy) -> int:
    return sum(p.numel() for p in policy.parameters())


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--skip-paper-timing", action="store_true", help="only count the paper preset's parameters"
    )
    args = parser.parse_args()
    dev = args.device
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, device {dev}")

    print("\n== parameter counts (state 16, action 4, 512 points, H=4) ==")
    for preset in ("small", "paper"):
        for cond in ("dp3", "full"):
            p = affordtraj_policy(preset, cond, "cpu")
            unet = count(p.model.unet)
            print(
                f"affordtraj preset={preset:5s} conditioning={cond:4s}: {count(p) / 1e6:8.2f} M "
                f"(U-Net {unet / 1e6:.2f} M, encoders {(count(p) - unet) / 1e6:.3f} M)"
            )
            del p
    for name, dims, emb in (("small", (64, 128, 256), 64), ("paper", (512, 1024, 2048), 128)):
        print(
            f"lerobot diffusion, U-Net {name} {dims}: "
            f"{count(diffusion_policy(dims, emb, 'cpu')) / 1e6:8.2f} M"
        )

    print(
        f"\n== small preset: train step at batch {args.batch_size}, chunk latency (medians of "
        f"{args.repeats}) =="
    )
    ours = affordtraj_policy("small", "full", dev)
    ours_dp3 = affordtraj_policy("small", "dp3", dev)
    theirs = diffusion_policy((64, 128, 256), 64, dev)
    train = interleaved(
        {
            "affordtraj": time_train_step(ours, "affordtraj", args.batch_size, dev),
            "affordtraj dp3": time_train_step(ours_dp3, "affordtraj", args.batch_size, dev),
            "diffusion": time_train_step(theirs, "diffusion", args.batch_size, dev),
        },
        args.repeats,
    )
    # The paper's pose sampler (its U-Net, 50 DDIM steps; the default before the MLP denoiser) beside ours.
    paper_pose = affordtraj_policy("small", "full", dev, pose_denoiser="unet", pose_num_inference_steps=50)
    # Cheaper pose samplers (the eval-pose table judges their error: docs/pose_model.md, "Latency").
    fewer = {n: affordtraj_policy("small", "full", dev, pose_num_inference_steps=n) for n in (5, 3)}
    chunk = interleaved(
        {
            "affordtraj": time_chunk(ours, "affordtraj", dev),
            "diffusion": time_chunk(theirs, "diffusion", dev),
            "affordtraj, pose U-Net x 50 DDIM": time_chunk(paper_pose, "affordtraj", dev),
            **{
                f"affordtraj, pose MLP x {n} DDIM": time_chunk(p, "affordtraj", dev) for n, p in fewer.items()
            },
        },
        max(args.repeats, 10),
    )
    pose_cfg = ours.config
    print(
        f"affordtraj pose sampler: {pose_cfg.pose_denoiser}, {pose_cfg.pose_num_inference_steps} DDIM steps"
    )
    for name in ("affordtraj", "diffusion"):
        print(
            f"{name:10s}: train step {train[name] * 1e3:8.1f} ms   select_action per 8-action chunk "
            f"(10 action DDIM steps) {chunk[name] * 1e3:7.1f} ms"
        )
    for n in fewer:
        other = f"affordtraj, pose MLP x {n} DDIM"
        print(
            f"{other}: select_action per 8-action chunk {chunk[other] * 1e3:7.1f} ms "
            f"({chunk[other] / chunk['diffusion']:.2f}x diffusion)"
        )
    name = "affordtraj, pose U-Net x 50 DDIM"
    print(f"{name}: select_action per 8-action chunk {chunk[name] * 1e3:7.1f} ms")
    print(
        f"affordtraj dp3: train step {train['affordtraj dp3'] * 1e3:8.1f} ms "
        f"({train['affordtraj dp3'] / train['diffusion']:.2f}x diffusion)"
    )
    print(
        f"ratio affordtraj/diffusion: train step {train['affordtraj'] / train['diffusion']:.2f}x, "
        f"chunk {chunk['affordtraj'] / chunk['diffusion']:.2f}x (pose U-Net x 50: "
        f"{chunk[name] / chunk['diffusion']:.2f}x)"
    )

    if not args.skip_paper_timing:
        print("\n== paper preset: chunk latency (batch 1) ==")
        ours_p = affordtraj_policy("paper", "full", dev)
        theirs_p = diffusion_policy((512, 1024, 2048), 128, dev)
        chunk_p = interleaved(
            {
                "affordtraj": time_chunk(ours_p, "affordtraj", dev),
                "diffusion": time_chunk(theirs_p, "diffusion", dev),
            },
            3,
        )
        for name, v in chunk_p.items():
            print(f"{name:10s}: select_action per 8-action chunk {v * 1e3:8.1f} ms")
        print(f"ratio affordtraj/diffusion: chunk {chunk_p['affordtraj'] / chunk_p['diffusion']:.2f}x")


if __name__ == "__main__":
    main()
