"""Pose-trajectory diffusion: future object poses T_{t+1..t+H} from the tracked pose history.

Poses are 7-vectors [t; q] (wxyz) in the target-object frame (eq:src_in_tgt). The denoiser is the
same FiLM 1D U-Net as the action model (widths [64, 128, 256], 64-dim step embedding, kernel 5,
8 groups), diffusing the motion ahead (translation and rotation increments from the last observed
pose), conditioned on the history and its last increment. Squared-cosine schedule with 100 training steps,
DDIM with 50 steps at inference; the quaternion part is renormalised and sign-canonicalised after
every denoising step (q and -q are one rotation; targets are canonicalised the same way), and DDIM
with eta = 0 makes a sample a deterministic function of the history and the initial noise.
The predicted clean sample is clipped to +-3 (normalized units) at each DDIM step: without it the
x0 estimate at the noisiest steps (alpha_bar ~ 0) explodes and an under-trained model samples poses
metres away (measured with an earlier absolute-pose parameterization: 130-170 mm errors at k = 1..4
without the clip, 15-33 mm with it, same model).
"""

import torch
from torch import Tensor, nn

from ..affordance.se3 import quat_canonical, quat_conjugate, quat_mul, quat_normalize
from .unet import UnetSpec, make_conditional_unet


class PoseTrajectoryDiffusion(nn.Module):
    """Diffusion model over (H, 7) future pose sequences.

    Args:
        history: Number of past poses conditioning the model (paper: 2).
        horizon: H, number of predicted future poses (paper: 4).
        down_dims, step_embed_dim, kernel_size, n_groups: U-Net sizes.
        num_train_timesteps, num_inference_steps, beta_schedule, beta_start, beta_end: diffusion schedule.
        translation_scale: Translation mapped to 1 inside the model (in the units of the poses).
        rotation_scale: sin(half-angle) of a rotation increment mapped to 1 inside the model.
        The diffused variable is the motion ahead: for each future pose, the translation increment
        t_k - t_last and the rotation increment q_k * q_last^-1 from the last observed pose, scaled
        by these two numbers. The condition is the history itself (where the object is in the target
        frame) and the last increment of the history (its velocity).
        renormalize_every_step: Renormalise + canonicalise q after each DDIM step (the paper); the
            final sample is always renormalised.
    """

    def __init__(
        self,
        history: int = 2,
        horizon: int = 4,
        down_dims: tuple[int, ...] = (64, 128, 256),
        step_embed_dim: int = 64,
        kernel_size: int = 5,
        n_groups: int = 8,
        num_train_timesteps: int = 100,
        num_inference_steps: int = 50,
        beta_schedule: str = "squaredcos_cap_v2",
        beta_start: float = 1e-4,
        beta_end: float = 0.02,
        translation_scale: float = 0.1,
        rotation_scale: float = 0.1,
        renormalize_every_step: bool = True,
    ):
        super().__init__()
        from diffusers.schedulers.scheduling_ddim import DDIMScheduler

        if horizon % (2 ** (len(down_dims) - 1)) != 0:
            raise ValueError(f"horizon ({horizon}) must be a multiple of 2 ** (len(down_dims) - 1).")
        self.history, self.horizon = history, horizon
        self.num_inference_steps = num_inference_steps
        self.renormalize_every_step = renormalize_every_step
        self.register_buffer("translation_scale", torch.tensor(float(translation_scale)))
        self.register_buffer("rotation_scale", torch.tensor(float(rotation_scale)))
        self.unet = make_conditional_unet(
            UnetSpec(7, tuple(down_dims), kernel_size, n_groups, step_embed_dim), global_cond_dim=(history + 1) * 7
        )
        self.scheduler = DDIMScheduler(
            num_train_timesteps=num_train_timesteps,
            beta_schedule=beta_schedule,
            beta_start=beta_start,
            beta_end=beta_end,
            clip_sample=True,
            clip_sample_range=3.0,
            prediction_type="epsilon",
        )

    def _increments(self, poses: Tensor, last: Tensor) -> Tensor:
        """(B, K, 7) poses -> scaled increments from `last` (B, 7): [dt / s_t, dq_w, dq_xyz / s_r]."""
        dt = (poses[..., :3] - last[:, None, :3]) / self.translation_scale
        dq = quat_canonical(quat_mul(quat_normalize(poses[..., 3:]), quat_conjugate(last[:, None, 3:])))
        return torch.cat([dt, dq[..., :1], dq[..., 1:] / self.rotation_scale], dim=-1)

    def _from_increments(self, x: Tensor, last: Tensor) -> Tensor:
        dq = self._unit_increment(x)
        q = quat_canonical(quat_mul(dq, last[:, None, 3:].expand_as(dq)))
        return torch.cat([x[..., :3] * self.translation_scale + last[:, None, :3], q], dim=-1)

    def _unit_increment(self, x: Tensor) -> Tensor:
        dq = torch.cat([x[..., 3:4], x[..., 4:] * self.rotation_scale], dim=-1)
        return quat_canonical(dq / dq.norm(dim=-1, keepdim=True).clamp_min(1e-8))

    def _fix_quaternions(self, x: Tensor) -> Tensor:
        """Renormalise and sign-canonicalise the rotation increment inside a (scaled) sample."""
        dq = self._unit_increment(x)
        return torch.cat([x[..., :3], dq[..., :1], dq[..., 1:] / self.rotation_scale], dim=-1)

    def _condition(self, history: Tensor) -> Tensor:
        last = history[:, -1]
        absolute = torch.cat([history[..., :3] / self.translation_scale, quat_canonical(history[..., 3:])], dim=-1)
        velocity = self._increments(history[:, -1:], history[:, -2])  # last step's increment
        return torch.cat([absolute.flatten(1), velocity.flatten(1)], dim=-1), last

    def _check_history(self, history: Tensor) -> None:
        if history.ndim != 3 or history.shape[1:] != (self.history, 7):
            raise ValueError(f"pose history has shape {tuple(history.shape)}, expected (B, {self.history}, 7).")
        if not torch.isfinite(history).all():
            raise ValueError("pose history contains NaN/inf: the object pose tracker lost the object.")
        norms = history[..., 3:].norm(dim=-1)
        if ((norms - 1).abs() > 1e-3).any():
            raise ValueError(
                f"pose history holds non-unit quaternions (norms {norms.min():.4f}..{norms.max():.4f}); "
                "poses must be [x y z qw qx qy qz] with unit quaternions."
            )

    def compute_loss(self, history: Tensor, future: Tensor) -> Tensor:
        """eq:traj_loss, MSE between the injected and the predicted noise. history (B, h, 7), future (B, H, 7)."""
        self._check_history(history)
        cond, last = self._condition(history)
        x0 = self._increments(future, last)
        noise = torch.randn_like(x0)
        t = torch.randint(0, self.scheduler.config.num_train_timesteps, (x0.shape[0],), device=x0.device)
        pred = self.unet(self.scheduler.add_noise(x0, noise, t), t, global_cond=cond)
        return nn.functional.mse_loss(pred, noise)

    @torch.no_grad()
    def sample(self, history: Tensor, noise: Tensor | None = None, generator: torch.Generator | None = None) -> Tensor:
        """(B, H, 7) future poses (unit, sign-canonical quaternions) from a (B, h, 7) history by DDIM."""
        self._check_history(history)
        cond, last = self._condition(history)
        shape = (history.shape[0], self.horizon, 7)
        x = noise if noise is not None else torch.randn(shape, generator=generator, dtype=cond.dtype)
        x = x.to(device=cond.device, dtype=cond.dtype)
        self.scheduler.set_timesteps(self.num_inference_steps)
        for t in self.scheduler.timesteps:
            ts = torch.full((shape[0],), int(t), dtype=torch.long, device=cond.device)
            x = self.scheduler.step(self.unet(x, ts, global_cond=cond), t, x, eta=0.0).prev_sample
            if self.renormalize_every_step:
                x = self._fix_quaternions(x)
        return self._from_increments(x, last)
