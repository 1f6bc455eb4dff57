"""Per-stage latency of the dynamic-affordance path on this machine (prints numbers, asserts nothing).

    .venv/bin/python benchmarks/bench_affordance.py [--repeats 10]

Stages: the real `affordtraj_anchor` step at an episode start (perception: retrieval + SIFT transfer on the
synthetic 192x192 RGB-D view) and on the frames after it; retrieval (once per episode: colour/shape embedding
of a 128x128 crop + nearest neighbour in a 60-entry memory), contact transfer (SIFT + RANSAC between two
crops, back-projection), pose DDIM (the default MLP denoiser, 10 steps), propagation, and the action DDIM (10
steps) with the trajectory encoder, for the small and paper presets at batch 1. The per-chunk path is pose
DDIM + propagation + action DDIM. The small preset is also timed with the paper's pose sampler (U-Net, 50 DDIM
steps) and with one torch thread, side by side, to show what the per-chunk latency is made of.
"""

import argparse
import statistics
import time

import numpy as np
import torch
from bench_policy import affordtraj_policy, obs_step

from lerobot_affordtraj.affordance.image_encoders import ColorShapeEncoder
from lerobot_affordtraj.affordance.memory import AffordanceMemory
from lerobot_affordtraj.affordance.transfer import SiftRansacMatcher, back_project, crop_object
from lerobot_affordtraj.geometry.se3 import pose_apply, pose_inverse, propagate


def median_ms(fn, repeats: int) -> float:
    fn()
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return statistics.median(samples) * 1e3


def textured(seed: int, angle: float = 0.0):
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((240, 320, 3), 90, np.uint8)
    tex = cv2.resize(
        rng.integers(0, 256, (12, 12, 3), dtype=np.uint8), (96, 96), interpolation=cv2.INTER_NEAREST
    )
    base = np.zeros_like(img)
    base[72:168, 112:208] = tex
    m = np.zeros((240, 320), np.uint8)
    m[72:168, 112:208] = 1
    a = cv2.getRotationMatrix2D((160, 120), angle, 1.0)
    mask = cv2.warpAffine(m, a, (320, 240), flags=cv2.INTER_NEAREST) > 0
    img[mask] = cv2.warpAffine(base, a, (320, 240))[mask]
    return img, mask


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")

    enc = ColorShapeEncoder()
    memory = AffordanceMemory()
    for i in range(60):
        img, mask = textured(i)
        crop, cmask, _ = crop_object(img, mask)
        memory.add(
            f"task{i % 3}",
            [0, 0, 0],
            enc.encode(crop[None], cmask[None])[0],
            [0, 0, 0, 1, 0, 0, 0],
            crop,
            [64, 64],
            enc.name,
        )
    tgt_img, tgt_mask = textured(7, angle=20)
    depth = np.full((240, 320), 0.6, np.float32)
    k = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    matcher = SiftRansacMatcher()

    def retrieval():
        crop, cmask, _ = crop_object(tgt_img, tgt_mask)
        return memory.retrieve("task1", enc.encode(crop[None], cmask[None])[0])

    def transfer():
        idx, _ = retrieval()
        crop, cmask, box = crop_object(tgt_img, tgt_mask)
        px = matcher.match(memory.crop[idx].numpy(), memory.contact_pixel[idx].numpy(), crop, cmask)
        return back_project(box.to_image(px), depth, k)

    print("\n== anchor step on the synthetic RGB-D scene (memory of 3 demos) ==")
    anchor_step_timings(args.repeats)

    print("\n== once per episode ==")
    print(
        "retrieval (crop + colour/shape embedding + NN in 60 entries): "
        f"{median_ms(retrieval, args.repeats):7.2f} ms"
    )
    print(
        "retrieval + SIFT/RANSAC transfer + back-projection:          "
        f"{median_ms(transfer, args.repeats):7.2f} ms"
    )

    variants = [
        ("small", {}),
        ("small", {"pose_denoiser": "unet", "pose_num_inference_steps": 50}),
        ("paper", {}),
    ]
    for preset, overrides in variants:
        policy = affordtraj_policy(preset, "full", **overrides).eval()
        model = policy.model
        obs = obs_step("affordtraj", "cpu")
        hist = {k: v[:, None].repeat(1, 2, *([1] * (v.ndim - 1))) for k, v in obs.items()}
        future = model.future_poses(hist)
        c_obj = pose_apply(
            pose_inverse(hist["observation.object_pose"][:, -1]), hist["observation.contact_point"][:, -1]
        )
        with torch.no_grad():
            pose_ms = median_ms(lambda model=model, hist=hist: model.predict_future_poses(hist), args.repeats)
            prop_ms = median_ms(lambda future=future, c_obj=c_obj: propagate(future, c_obj), args.repeats)
            act_ms = median_ms(
                lambda model=model, hist=hist: model.conditional_sample(model.encode_observations(hist)),
                args.repeats,
            )
        print(f"\n== per 8-action chunk, preset {preset} {overrides or ''} (batch 1) ==")
        print(
            f"pose DDIM ({policy.config.pose_denoiser}, {model.pose_model.num_inference_steps} steps): "
            f"{pose_ms:8.2f} ms"
        )
        print(f"propagation:                {prop_ms:8.3f} ms")
        print(f"action DDIM (10 steps, incl. encoders and the pose DDIM inside encode): {act_ms:8.2f} ms")
        print(
            f"per-chunk path total ~ {act_ms + prop_ms:8.2f} ms "
            "(the action timing already contains the pose DDIM)"
        )
        if preset == "small" and not overrides:
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            with torch.no_grad():
                one = median_ms(
                    lambda model=model, hist=hist: model.conditional_sample(model.encode_observations(hist)),
                    args.repeats,
                )
            torch.set_num_threads(threads)
            print(f"per-chunk path with 1 torch thread (vs {threads}): {one:8.2f} ms")


def anchor_step_timings(repeats: int) -> None:
    from lerobot.lerobot_types import TransitionKey

    from lerobot_affordtraj.affordance.anchor import memory_entry_from_view, rgbd_view
    from lerobot_affordtraj.constants import OBS_EPISODE_STEP
    from lerobot_affordtraj.processors.anchor_step import AffordTrajAnchorStep
    from lerobot_affordtraj.synthetic import SEG_BOX, SYNTHETIC_TASK, SyntheticScene

    def observation(seed: int, t: int) -> dict:
        scene = SyntheticScene.sample(np.random.default_rng(seed))
        frame = scene.frame(t, scene.ee0, 512, camera=True)
        obs = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)).unsqueeze(0) for k, v in frame.items()}
        obs["observation.images.top"] = obs["observation.images.top"].permute(0, 3, 1, 2) / 255.0
        obs[OBS_EPISODE_STEP] = torch.tensor([[float(t)]])
        return obs

    memory, enc = AffordanceMemory(), ColorShapeEncoder()
    for seed in range(3):
        obs = observation(seed, 0)
        contact = SyntheticScene.sample(np.random.default_rng(seed)).contact(0)
        entry = memory_entry_from_view(
            rgbd_view(obs, "top", 0, [SEG_BOX]), contact, obs["observation.object_pose"][0].numpy(), enc
        )
        memory.add(SYNTHETIC_TASK, encoder=enc.name, **entry)
    step = AffordTrajAnchorStep(camera="top", target_segmentation_ids=[SEG_BOX])
    step.set_memory(memory)
    start, later = observation(100, 0), observation(100, 5)
    complementary = {"task": [SYNTHETIC_TASK]}

    def call(obs):
        return step({TransitionKey.OBSERVATION: obs, TransitionKey.COMPLEMENTARY_DATA: complementary})

    print(
        "episode start (crop, embed, retrieve, SIFT transfer, back-project): "
        f"{median_ms(lambda: call(start), repeats):7.2f} ms"
    )
    call(start)
    print(
        "later frames (carry c~ with the tracked pose):                    "
        f"{median_ms(lambda: call(later), repeats):7.3f} ms"
    )


if __name__ == "__main__":
    main()
