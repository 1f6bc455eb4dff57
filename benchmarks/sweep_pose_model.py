"""Fast pose-model sweep: train only the pose-trajectory model on a dataset's poses, then score it on held-out
demos against hold-last and constant velocity (prints numbers, asserts nothing).

    .venv/bin/python benchmarks/sweep_pose_model.py --train data/pushcube --heldout data/pushcube_heldout \
        [--steps 4000 --batch 64 --denoiser mlp --state 1 --noise_prob 0.5 --repeats 4 --ddim 10 \
         --prediction epsilon --state_delta 0]

With another job on the same cores, run it with OMP_NUM_THREADS=1: two threads fighting for one core made
it 5-8x slower here.

Why: `lerobot-train` trains the pose model beside the action model (~25 min per PushCube run here); this loop
trains the same `PoseTrajectoryDiffusion` on the same normalized inputs (the policy's geometry normalizer
from the dataset stats, MIN_MAX state) in about a minute, so design choices can be compared quickly. The
numbers that count come from `affordtraj-eval-pose` on a real checkpoint (docs/pose_model.md).
"""

import argparse
import time

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_affordtraj.constants import OBS_STATE
from lerobot_affordtraj.geometry.se3 import pose_compose, pose_in_frame
from lerobot_affordtraj.nn.pose_trajectory import RESIDUAL_DIM, PoseTrajectoryDiffusion
from lerobot_affordtraj.pose_eval import episode_errors, perturb_history, read_episodes, summarize
from lerobot_affordtraj.processors.geometry_normalizer import AffordTrajGeometryNormalizerStep

H = 4


def frames(episodes):
    """Every frame's (history (2, 7), target (2, 7), state (2, S), future (H, 7), valid (H,)), stacked."""
    out = [[] for _ in range(5)]
    for e in episodes:
        n = len(e.object_pose)
        idx = np.stack([np.maximum(np.arange(n) - 1, 0), np.arange(n)], 1)
        fut = np.arange(n)[:, None] + np.arange(1, H + 1)[None]
        for lst, arr in zip(
            out,
            (
                e.object_pose[idx],
                e.target_pose[idx],
                e.state[idx],
                e.object_pose[np.minimum(fut, n - 1)],
                fut < n,
            ),
            strict=True,
        ):
            lst.append(arr)
    return [torch.as_tensor(np.concatenate(a)) for a in out]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", required=True)
    ap.add_argument("--heldout", required=True)
    ap.add_argument("--train_episodes", default=None, help="start:stop of --train's episodes (default: all)")
    ap.add_argument("--heldout_episodes", default=None, help="start:stop of --heldout's episodes")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3, help="the policy's pose_optimizer_lr")
    ap.add_argument("--denoiser", default="mlp")
    ap.add_argument("--ddim", type=int, default=10)
    ap.add_argument("--state", type=int, default=1, help="condition on the robot state (1) or not (0)")
    ap.add_argument("--noise_mm", type=float, default=2.0, help="training history noise, per axis")
    ap.add_argument("--noise_deg", type=float, default=1.0)
    ap.add_argument("--noise_prob", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--initial_noise", default="zero", choices=("zero", "seeded"))
    ap.add_argument("--rotation_ref", default="auto", choices=("auto", "velocity", "hold"))
    ap.add_argument("--prediction", default="epsilon", choices=("epsilon", "sample"))
    ap.add_argument("--hidden", type=int, default=256, help="width of the MLP denoiser's blocks")
    ap.add_argument("--blocks", type=int, default=3, help="residual blocks of the MLP denoiser")
    ap.add_argument("--weight_decay", type=float, default=1e-6)
    ap.add_argument("--state_delta", type=int, default=0, help="condition on the state's last increment (1)")
    ap.add_argument("--clip", type=float, default=5.0, help="x0 clip range of the DDIM steps (scale units)")
    ap.add_argument("--velocity_divisor", type=float, default=1.0, help="the policy's pose_velocity_divisor")
    ap.add_argument("--exact_scale", type=int, default=1, help="the policy's pose_exact_history_scale (1)")
    ap.add_argument("--seed", type=int, default=0, help="torch seed of the training run")
    args = ap.parse_args()
    torch.manual_seed(args.seed)

    train = LeRobotDataset("local/train", root=args.train)
    stats = train.meta.stats
    geometry = AffordTrajGeometryNormalizerStep.from_stats({}, stats)
    scale = geometry.xyz_centre_and_scale()[1]
    smin, smax = (torch.as_tensor(stats[OBS_STATE][k]).float() for k in ("min", "max"))

    def norm_pose(p):
        return torch.cat([geometry.normalize_points(p[..., :3]), p[..., 3:]], -1)

    def inputs(h, tg, s):
        """(frame, history, extra condition, delta condition) as `AffordTrajModel` builds them."""
        frame = norm_pose(tg[:, -1])
        history = pose_in_frame(frame[:, None], norm_pose(h))
        state = 2 * (s - smin) / (smax - smin).clamp_min(1e-8) - 1
        extra = torch.cat([state.flatten(1), norm_pose(h[:, -1])], -1) if args.state else None
        return frame, history, extra, (state[:, -1] - state[:, -2]) if args.state_delta else None

    def span(text):
        return None if text is None else list(range(*map(int, text.split(":"))))

    hist, tgt, st, fut, valid = frames(read_episodes(train, span(args.train_episodes)))
    hist, tgt, st, fut = hist.float(), tgt.float(), st.float(), fut.float()

    model = PoseTrajectoryDiffusion(
        denoiser=args.denoiser,
        num_inference_steps=args.ddim,
        extra_cond_dim=(2 * st.shape[-1] + 7) * args.state,
        delta_cond_dim=st.shape[-1] * args.state_delta,
        history_noise_mm=args.noise_mm,
        history_noise_deg=args.noise_deg,
        history_noise_prob=args.noise_prob,
        rotation_reference=args.rotation_ref,
        prediction_type=args.prediction,
        mlp_hidden_dim=args.hidden,
        mlp_num_blocks=args.blocks,
        clip_sample_range=args.clip,
        velocity_divisor=args.velocity_divisor,
        exact_history_scale=bool(args.exact_scale),
    )
    model.metres_per_unit.fill_(float(scale))
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: min(1.0, (i + 1) / 200) * 0.5 * (1 + np.cos(np.pi * i / args.steps))
    )
    print(f"{len(hist)} training frames, {sum(p.numel() for p in model.parameters()) / 1e6:.2f} M parameters")
    t0 = time.time()
    model.train()
    for i in range(args.steps):
        b = torch.randint(0, len(hist), (args.batch,))
        frame, history, extra, delta = inputs(hist[b], tgt[b], st[b])
        future = pose_in_frame(frame[:, None], norm_pose(fut[b]))
        loss = model.compute_loss(history, future, valid[b], extra, repeats=args.repeats, delta_cond=delta)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if i % 1000 == 0 or i == args.steps - 1:
            print(f"step {i}: loss {loss.item():.3f} ({time.time() - t0:.0f} s)")
    model.eval()
    print(f"rotation reference: {model.rotation_reference}")
    tracked = [False]

    def predict(h, tg, s):
        frame, history, extra, delta = inputs(h.float(), tg.float(), s.float())
        shape = (h.shape[0], H, RESIDUAL_DIM)
        noise = (
            torch.zeros(shape)
            if args.initial_noise == "zero"
            else torch.randn(shape, generator=torch.Generator().manual_seed(0))
        )
        out = pose_compose(
            frame[:, None],
            model.sample(history, noise=noise, extra_cond=extra, noisy_history=tracked[0], delta_cond=delta),
        )
        return torch.cat([geometry.unnormalize_points(out[..., :3]), out[..., 3:]], -1).double()

    heldout = read_episodes(LeRobotDataset("local/heldout", root=args.heldout), span(args.heldout_episodes))
    for mm, deg in ((0.0, 0.0), (2.0, 1.0)):
        tracked[0] = mm > 0
        gen = torch.Generator().manual_seed(0)
        errors = [
            episode_errors(e, H, predict, perturb_history(e.object_pose, mm, deg, gen) if mm else None)
            for e in heldout
        ]
        s = summarize(errors, H, n_boot=500)["moving"]
        print(
            f"\nhistory noise {mm:g} mm / {deg:g} deg, moving frames ({s['frames']}): model / hold / CV, "
            "and the paired 95 % interval of model - CV and model - hold"
        )
        for metric in ("translation_mm", "rotation_deg"):
            for k, c in s[metric].items():
                print(
                    f"  {metric:14s} {k}: {c['model']['mean']:6.2f} / {c['hold']['mean']:6.2f} / "
                    f"{c['constant_velocity']['mean']:6.2f}   model-CV "
                    f"[{c['model-constant_velocity']['lo']:6.2f}, "
                    f"{c['model-constant_velocity']['hi']:6.2f}]  model-hold [{c['model-hold']['lo']:6.2f}, "
                    f"{c['model-hold']['hi']:6.2f}]"
                )


if __name__ == "__main__":
    main()
