"""Pose-trajectory diffusion: future object poses T_{t+1..t+H} from the tracked pose history.

Poses are 7-vectors [t; q] (wxyz) in the target-object frame (eq:src_in_tgt). What is diffused is
each future pose's deviation from a reference continuation of the history (`reference`: constant-velocity
translation; the rotation held or continued at its last angular velocity, `rotation_reference`): 6 numbers
per step, the translation residual and the rotation residual as a rotation vector, divided by
scales fitted to the training data, one per future step k and channel (their RMS over the first
`scale_fit_batches` training batches, kept as buffers in the checkpoint). A zero sample is the reference,
and the diffused variable has unit scale whatever the task's speeds and the point cloud's extent. Rotations
are rebuilt from rotation vectors, so every sample is a unit quaternion by construction (the
paper diffuses [t; q] and renormalises q after each step). See docs/pose_model.md.

Denoiser: the paper's FiLM 1D U-Net (`denoiser="unet"`) or a residual MLP over the flattened H x 6
sequence (`"mlp"`), which costs a fraction of the U-Net per step at H = 4. Condition: the history in
the target frame, its last increment (velocity) in residual units, and an optional extra vector
(e.g. the robot-state history). DDIM with eta = 0: a sample is a deterministic function of the
condition and the initial noise.
"""

import logging

import torch
from lerobot.policies.diffusion.modeling_diffusion import DiffusionSinusoidalPosEmb
from torch import Tensor, nn

from ..geometry.se3 import (
    constant_velocity,
    perturb_poses,
    quat_canonical,
    quat_conjugate,
    quat_mul,
    quat_to_rotvec,
    rotvec_to_quat,
)
from .unet import UnetSpec, make_conditional_unet

logger = logging.getLogger(__name__)

#: Channels of the diffused variable per future step: translation residual (3) + rotation vector (3).
RESIDUAL_DIM = 6
DENOISERS = ("unet", "mlp")
#: What the rotation residual is taken against: the last rotation continued at its last angular velocity
#: ("velocity"), or the last rotation held ("hold": objects that mostly slide keep their orientation).
ROTATION_REFERENCES = ("velocity", "hold")  # index = the stored `rotation_reference_code`
#: Chosen from the training data: the reference whose rotation residual is smaller on the exact histories of
#: the first `scale_fit_batches` batches (held until then); stored as code -1 until chosen.
AUTO_REFERENCE = "auto"
#: What the denoiser predicts: the injected noise ("epsilon", the paper's eq:traj_loss) or the clean
#: residual ("sample"): an x0 estimate read off an epsilon prediction at high noise is the prediction
#: divided by sqrt(alpha_bar) (~0.15 at the last step), which amplifies its error.
PREDICTION_TYPES = ("epsilon", "sample")  # index = the stored `prediction_type_code`


class PoseDenoiserMLP(nn.Module):
    """eps_theta(x_k, k, cond) for short sequences: the flattened (H, D) sample, the step embedding
    and the condition go through residual blocks (LayerNorm -> Linear -> Mish -> Linear).

    Args:
        horizon, dim: Shape (H, D) of the denoised sequence.
        cond_dim: Width of the global condition.
        hidden_dim: Width of the residual blocks.
        num_blocks: Number of residual blocks.
        step_embed_dim: Width of the sinusoidal diffusion-step embedding.
    """

    def __init__(
        self,
        horizon: int,
        dim: int,
        cond_dim: int,
        hidden_dim: int = 256,
        num_blocks: int = 3,
        step_embed_dim: int = 64,
    ):
        super().__init__()
        self.horizon, self.dim = horizon, dim
        self.step_embed = nn.Sequential(
            DiffusionSinusoidalPosEmb(step_embed_dim),
            nn.Linear(step_embed_dim, 4 * step_embed_dim),
            nn.Mish(),
            nn.Linear(4 * step_embed_dim, step_embed_dim),
        )
        self.inp = nn.Linear(horizon * dim + cond_dim + step_embed_dim, hidden_dim)
        self.blocks = nn.ModuleList(
            nn.Sequential(
                nn.LayerNorm(hidden_dim),
                nn.Linear(hidden_dim, hidden_dim),
                nn.Mish(),
                nn.Linear(hidden_dim, hidden_dim),
            )
            for _ in range(num_blocks)
        )
        self.out = nn.Sequential(nn.LayerNorm(hidden_dim), nn.Linear(hidden_dim, horizon * dim))

    def forward(self, x: Tensor, timestep: Tensor, global_cond: Tensor) -> Tensor:
        """x (B, H, D), timestep (B,), global_cond (B, C) -> (B, H, D)."""
        h = self.inp(torch.cat([x.flatten(1), global_cond, self.step_embed(timestep)], dim=-1))
        for block in self.blocks:
            h = h + block(h)
        return self.out(h).reshape(-1, self.horizon, self.dim)


class PoseTrajectoryDiffusion(nn.Module):
    """Diffusion model over (H, 7) future pose sequences (module docstring).

    Args:
        history: Number of past poses conditioning the model (paper: 2; at least 2 for the velocity).
        horizon: H, number of predicted future poses (paper: 4).
        denoiser: "unet" (the paper's FiLM U-Net) or "mlp".
        down_dims, step_embed_dim, kernel_size, n_groups: U-Net sizes (step_embed_dim also for "mlp").
        mlp_hidden_dim, mlp_num_blocks: MLP sizes.
        extra_cond_dim: Width of an extra condition vector passed to `compute_loss` / `sample` (0: none).
        delta_cond_dim: Width of a velocity-like condition (e.g. the robot state's last increment) passed
            as `delta_cond`: divided by its per-channel RMS, fitted on the same first training batches as
            the residual scales, so a small displacement is a unit-scale input (0: none).
        velocity_divisor: The history's last increment enters the condition in units of the k = 1
            residual scale times this factor. At 1 a fast object's velocity is a large input (~5 at
            17 mm per step on StackCube) that the network can use to tell training episodes apart; a
            larger divisor makes the prediction a smoother function of speed (docs/pose_model.md).
        num_train_timesteps, num_inference_steps, beta_schedule, beta_start, beta_end: diffusion schedule.
        clip_sample_range: The x0 estimate is clipped to +-this at each DDIM step (residuals have unit RMS).
        scale_fit_batches: Training batches whose residual RMS sets the scales (then frozen).
        min_scale: Floor of each scale (units of the poses; keeps a channel that never moves finite).
        history_noise_mm, history_noise_deg, history_noise_prob: In training, each sample's history gets
            tracker-like noise (per-axis translation std in mm, rotation std in deg; `se3.perturb_poses`)
            with this probability, so the model learns to predict from noisy tracked poses. Needs
            `metres_per_unit` (the poses' unit in metres), a buffer the policy sets from the dataset stats.
            With noise on, the condition carries one more value, 1 for a noised history and 0 for an exact
            one, so one model serves exact poses (simulation) and tracked ones (`sample(noisy_history=...)`).
        exact_history_scale: Exact and noised histories get residual scales of their own (each fitted on
            its own samples). With one shared scale the tracker noise sets it (about 5 mm at k = 1 under
            2 mm / 1° noise), so an exact history's sub-millimetre correction is a few hundredths of a unit;
            with its own scale it is a unit-size target. Without history noise: one scale (all are exact).
    """

    def __init__(
        self,
        history: int = 2,
        horizon: int = 4,
        denoiser: str = "unet",
        down_dims: tuple[int, ...] = (64, 128, 256),
        step_embed_dim: int = 64,
        kernel_size: int = 5,
        n_groups: int = 8,
        mlp_hidden_dim: int = 256,
        mlp_num_blocks: int = 3,
        extra_cond_dim: int = 0,
        delta_cond_dim: int = 0,
        velocity_divisor: float = 1.0,
        num_train_timesteps: int = 100,
        num_inference_steps: int = 50,
        beta_schedule: str = "squaredcos_cap_v2",
        beta_start: float = 1e-4,
        beta_end: float = 0.02,
        clip_sample_range: float = 5.0,
        scale_fit_batches: int = 20,
        min_scale: float = 1e-4,
        history_noise_mm: float = 0.0,
        history_noise_deg: float = 0.0,
        history_noise_prob: float = 0.0,
        rotation_reference: str = "velocity",
        prediction_type: str = "epsilon",
        exact_history_scale: bool = False,
    ):
        super().__init__()
        from diffusers.schedulers.scheduling_ddim import DDIMScheduler

        if history < 2:
            raise ValueError(
                f"the pose model needs a history of at least 2 poses (its velocity), got {history}."
            )
        if denoiser not in DENOISERS:
            raise ValueError(f"pose denoiser must be one of {DENOISERS}, got {denoiser!r}.")
        if rotation_reference not in (*ROTATION_REFERENCES, AUTO_REFERENCE):
            raise ValueError(
                f"rotation_reference must be one of {(*ROTATION_REFERENCES, AUTO_REFERENCE)}, "
                f"got {rotation_reference!r}."
            )
        # Persistent, so the weights say which reference they were trained with; checkpoints written before
        # the option lack it and load as "velocity" (what they used), see `_fill_rotation_reference`.
        auto = rotation_reference == AUTO_REFERENCE
        code = -1 if auto else ROTATION_REFERENCES.index(rotation_reference)
        self.register_buffer("rotation_reference_code", torch.tensor(code, dtype=torch.long))
        if auto:  # mean square of the exact histories' rotation residual against each reference
            self.register_buffer("auto_rotation_sq_mean", torch.zeros(len(ROTATION_REFERENCES)))
        if prediction_type not in PREDICTION_TYPES:
            raise ValueError(f"prediction_type must be one of {PREDICTION_TYPES}, got {prediction_type!r}.")
        # Persistent as well: checkpoints written before the option predicted the noise.
        self.register_buffer(
            "prediction_type_code", torch.tensor(PREDICTION_TYPES.index(prediction_type), dtype=torch.long)
        )
        self._register_load_state_dict_pre_hook(self._fill_rotation_reference)
        self._register_load_state_dict_pre_hook(self._fill_prediction_type)
        self.history, self.horizon, self.extra_cond_dim = history, horizon, extra_cond_dim
        self.delta_cond_dim = delta_cond_dim
        if not velocity_divisor > 0:
            raise ValueError(f"velocity_divisor must be > 0, got {velocity_divisor}.")
        self.velocity_divisor = float(velocity_divisor)
        self.num_inference_steps = num_inference_steps
        self.scale_fit_batches, self.min_scale = scale_fit_batches, min_scale
        # Residual scales (H, 6), one per future step and channel (residuals grow with k), and their running
        # mean of squares; persistent, so a checkpoint keeps them.
        self.register_buffer("residual_scale", torch.ones(horizon, RESIDUAL_DIM))
        self.register_buffer("residual_sq_mean", torch.zeros(horizon, RESIDUAL_DIM))
        self.register_buffer("scale_batches_seen", torch.zeros((), dtype=torch.long))
        if delta_cond_dim:
            self.register_buffer("delta_scale", torch.ones(delta_cond_dim))
            self.register_buffer("delta_sq_mean", torch.zeros(delta_cond_dim))
        self.history_noise = (history_noise_mm, history_noise_deg, history_noise_prob)
        self.register_buffer("metres_per_unit", torch.tensor(float("nan")))
        self.noise_flag = history_noise_prob > 0 and (history_noise_mm > 0 or history_noise_deg > 0)
        # Without history noise every history is exact: the one scale is theirs.
        self.exact_history_scale = bool(exact_history_scale) and self.noise_flag
        if self.exact_history_scale:
            self.register_buffer("exact_residual_scale", torch.ones(horizon, RESIDUAL_DIM))
            self.register_buffer("exact_residual_sq_mean", torch.zeros(horizon, RESIDUAL_DIM))
        cond_dim = history * 7 + RESIDUAL_DIM + extra_cond_dim + delta_cond_dim + int(self.noise_flag)
        if denoiser == "unet":
            if horizon % (2 ** (len(down_dims) - 1)) != 0:
                raise ValueError(f"horizon ({horizon}) must be a multiple of 2 ** (len(down_dims) - 1).")
            self.denoiser = make_conditional_unet(
                UnetSpec(RESIDUAL_DIM, tuple(down_dims), kernel_size, n_groups, step_embed_dim),
                global_cond_dim=cond_dim,
            )
        else:
            self.denoiser = PoseDenoiserMLP(
                horizon, RESIDUAL_DIM, cond_dim, mlp_hidden_dim, mlp_num_blocks, step_embed_dim
            )
        self.scheduler = DDIMScheduler(
            num_train_timesteps=num_train_timesteps,
            beta_schedule=beta_schedule,
            beta_start=beta_start,
            beta_end=beta_end,
            clip_sample=True,
            clip_sample_range=clip_sample_range,
            prediction_type=prediction_type,
        )

    # Constant-velocity reference and residuals -------------------------------------------------------

    @property
    def rotation_reference(self) -> str:
        """The reference in use: "velocity", "hold", or "auto" until the training chose (held until then)."""
        code = int(self.rotation_reference_code)
        return AUTO_REFERENCE if code < 0 else ROTATION_REFERENCES[code]

    @property
    def prediction_type(self) -> str:
        return PREDICTION_TYPES[int(self.prediction_type_code)]

    def _fill_prediction_type(self, state_dict, prefix, *args, **kwargs) -> None:
        """Older weights lack the code: they predicted the noise. The scheduler follows the loaded code."""
        key = prefix + "prediction_type_code"
        if key not in state_dict:
            state_dict[key] = torch.tensor(PREDICTION_TYPES.index("epsilon"), dtype=torch.long)
        self.scheduler.register_to_config(prediction_type=PREDICTION_TYPES[int(state_dict[key])])

    def _fill_rotation_reference(self, state_dict, prefix, *args, **kwargs) -> None:
        """Older weights lack the code (they used "velocity"); the statistics "auto" chose from are dropped
        when this model was built with the chosen reference (a config saved after loading names it)."""
        if not hasattr(self, "auto_rotation_sq_mean"):
            state_dict.pop(prefix + "auto_rotation_sq_mean", None)
        key = prefix + "rotation_reference_code"
        if key not in state_dict:
            logger.info(
                "pose model weights without rotation_reference_code (saved before the option): "
                "their rotation residual is taken from constant velocity ('velocity')."
            )
            state_dict[key] = torch.tensor(ROTATION_REFERENCES.index("velocity"), dtype=torch.long)

    def reference(self, history: Tensor) -> Tensor:
        """(B, H, 7) the poses a zero residual means: constant-velocity translation, and the rotation
        continued at its last angular velocity or held (`rotation_reference`)."""
        # "hold" also while "auto" has not chosen yet.
        return self._reference(history, "velocity" if self.rotation_reference == "velocity" else "hold")

    def _reference(self, history: Tensor, rotation: str) -> Tensor:
        """(B, H, 7) constant-velocity translation with the rotation continued ("velocity") or held."""
        ref = constant_velocity(history, self.horizon)
        if rotation == "hold":
            ref = torch.cat([ref[..., :3], history[:, -1:, 3:].expand(-1, self.horizon, -1)], dim=-1)
        return ref

    def residuals(self, future: Tensor, reference: Tensor) -> Tensor:
        """(B, H, 6) unscaled [t - t_ref, rotvec(q q_ref^-1)] of future poses against reference poses."""
        dq = quat_mul(future[..., 3:], quat_conjugate(reference[..., 3:]))
        return torch.cat([future[..., :3] - reference[..., :3], quat_to_rotvec(dq)], dim=-1)

    def apply_residuals(self, residual: Tensor, reference: Tensor) -> Tensor:
        """Inverse of `residuals`: (B, H, 7) poses from unscaled (B, H, 6) residuals."""
        q = quat_mul(rotvec_to_quat(residual[..., 3:]), reference[..., 3:])
        return torch.cat([reference[..., :3] + residual[..., :3], quat_canonical(q)], dim=-1)

    def _fit_scale(self, residual: Tensor, mask: Tensor, delta_cond: Tensor | None, noisy: Tensor) -> None:
        """Running RMS of the residuals (and of `delta_cond`) over the first `scale_fit_batches` batches;
        with `exact_history_scale`, `residual_scale` from the noised samples and `exact_residual_scale`
        from the exact ones."""
        if int(self.scale_batches_seen) >= self.scale_fit_batches or not mask.any(0).all():
            return
        if self.exact_history_scale:
            exact = mask & ~noisy[:, None]
            mask = mask & noisy[:, None]
            if not (mask.any(0).all() and exact.any(0).all()):
                return
            self.exact_residual_sq_mean.copy_(
                self._running_sq_mean(self.exact_residual_sq_mean, residual, exact)
            )
            self.exact_residual_scale.copy_(self.exact_residual_sq_mean.sqrt().clamp_min(self.min_scale))
        self.residual_sq_mean.copy_(self._running_sq_mean(self.residual_sq_mean, residual, mask))
        if self.delta_cond_dim and delta_cond is not None:  # None: `_condition` names the missing input
            n = self.scale_batches_seen.to(delta_cond.dtype)
            self.delta_sq_mean.copy_((self.delta_sq_mean * n + delta_cond.detach().pow(2).mean(0)) / (n + 1))
            self.delta_scale.copy_(self.delta_sq_mean.sqrt().clamp_min(1e-6))
        self.scale_batches_seen += 1
        self.residual_scale.copy_(self.residual_sq_mean.sqrt().clamp_min(self.min_scale))

    def _running_sq_mean(self, running: Tensor, residual: Tensor, mask: Tensor) -> Tensor:
        """`running` (H, 6) updated with this batch's masked mean of squares (one more batch seen)."""
        w = mask.to(residual.dtype)[..., None]
        sq = (residual.detach().pow(2) * w).sum(0) / w.sum(0)
        n = self.scale_batches_seen.to(sq.dtype)
        return (running * n + sq) / (n + 1)

    def _scale(self, noisy: Tensor) -> Tensor:
        """(B, H, 6) or (H, 6): the residual scale of each sample's kind of history (noised or exact)."""
        if not self.exact_history_scale:
            return self.residual_scale
        return torch.where(noisy[:, None, None], self.residual_scale, self.exact_residual_scale)

    def _choose_rotation_reference(self, history: Tensor, future: Tensor, future_mask: Tensor | None) -> None:
        """With "auto": over the first `scale_fit_batches` batches, the mean square of the exact rotation
        residual against constant angular velocity and against the held orientation; then the smaller one
        becomes the reference. Choosing "velocity" restarts the scale fit, which so far measured "hold"."""
        valid = torch.ones(future.shape[:2], dtype=torch.bool, device=future.device)
        valid = valid if future_mask is None else future_mask.to(torch.bool)
        if not valid.any():
            return
        sq = torch.stack(
            [
                self.residuals(future, self._reference(history, r))[..., 3:].pow(2).sum(-1)[valid].mean()
                for r in ROTATION_REFERENCES
            ]
        ).detach()
        n = self.scale_batches_seen.to(sq.dtype)
        self.auto_rotation_sq_mean.copy_((self.auto_rotation_sq_mean * n + sq) / (n + 1))
        if int(self.scale_batches_seen) + 1 < self.scale_fit_batches:
            return
        code = int(self.auto_rotation_sq_mean.argmin())
        rms = self.auto_rotation_sq_mean.sqrt().rad2deg().tolist()
        logger.info(
            "pose model: rotation reference %r (exact-history rotation residual RMS over %d batches: "
            "velocity %.3f deg, hold %.3f deg)",
            ROTATION_REFERENCES[code],
            self.scale_fit_batches,
            *rms,
        )
        self.rotation_reference_code.fill_(code)
        if ROTATION_REFERENCES[code] == "velocity":  # the scales so far were fitted against "hold"
            self.residual_sq_mean.zero_()
            if self.exact_history_scale:
                self.exact_residual_sq_mean.zero_()
            self.scale_batches_seen.zero_()

    def _noisy_history(self, history: Tensor) -> tuple[Tensor, Tensor]:
        """(history with noise on a random `history_noise_prob` of the samples, (B,) bool noised)."""
        mm, deg, prob = self.history_noise
        if not self.noise_flag:
            return history, torch.zeros(history.shape[0], dtype=torch.bool, device=history.device)
        if not torch.isfinite(self.metres_per_unit):
            raise ValueError(
                "pose history noise is set but the pose model does not know the poses' unit "
                "(metres_per_unit); build the policy with the dataset stats (make_policy does)."
            )
        noisy = perturb_poses(history, mm / 1000.0 / float(self.metres_per_unit), deg)
        pick = torch.rand(history.shape[0], device=history.device) < prob
        return torch.where(pick[:, None, None], noisy, history), pick

    # Conditioning ----------------------------------------------------------------------------------------

    def _condition(
        self, history: Tensor, extra_cond: Tensor | None, noisy: Tensor, delta_cond: Tensor | None = None
    ) -> Tensor:
        step = self.residuals(history[:, -1:], history[:, -2:-1])[:, 0]
        velocity = step / (self.residual_scale[0] * self.velocity_divisor)
        parts = [history[..., :3].flatten(1), quat_canonical(history[..., 3:]).flatten(1), velocity]
        if self.noise_flag:
            parts.append(noisy.to(history.dtype)[:, None])
        if self.extra_cond_dim:
            if extra_cond is None or extra_cond.shape != (history.shape[0], self.extra_cond_dim):
                got = None if extra_cond is None else tuple(extra_cond.shape)
                raise ValueError(
                    f"the pose model needs an extra condition of shape (B, {self.extra_cond_dim}), got {got}."
                )
            parts.append(extra_cond)
        if self.delta_cond_dim:
            if delta_cond is None or delta_cond.shape != (history.shape[0], self.delta_cond_dim):
                got = None if delta_cond is None else tuple(delta_cond.shape)
                raise ValueError(
                    f"the pose model needs a delta condition of shape (B, {self.delta_cond_dim}), got {got}."
                )
            parts.append(delta_cond / self.delta_scale)
        return torch.cat(parts, dim=-1)

    def _check_history(self, history: Tensor) -> None:
        if history.ndim != 3 or history.shape[1:] != (self.history, 7):
            raise ValueError(
                f"pose history has shape {tuple(history.shape)}, expected (B, {self.history}, 7)."
            )
        if not torch.isfinite(history).all():
            raise ValueError("pose history contains NaN/inf: the object pose tracker lost the object.")
        norms = history[..., 3:].norm(dim=-1)
        if ((norms - 1).abs() > 1e-3).any():
            raise ValueError(
                f"pose history holds non-unit quaternions (norms {norms.min():.4f}..{norms.max():.4f}); "
                "poses must be [x y z qw qx qy qz] with unit quaternions."
            )

    # Training and sampling -----------------------------------------------------------------------------

    def compute_loss(
        self,
        history: Tensor,
        future: Tensor,
        future_mask: Tensor | None = None,
        extra_cond: Tensor | None = None,
        repeats: int = 1,
        delta_cond: Tensor | None = None,
    ) -> Tensor:
        """eq:traj_loss: MSE between the injected noise (or, with prediction_type "sample", the clean
        scaled residual) and the denoiser's prediction, over the valid future steps.

        Args:
            history: (B, h, 7) past poses, target frame.
            future: (B, H, 7) ground-truth future poses.
            future_mask: (B, H) bool, True where the future pose exists (False past the episode's end:
                those entries are excluded from the loss and from the scale fit). None: all valid.
            extra_cond: (B, extra_cond_dim) when the model was built with one.
            delta_cond: (B, delta_cond_dim) when the model was built with one.
            repeats: Draws of diffusion step, noise (and history noise) per sample: more signal per batch
                for a model whose inputs are tiny.
        """
        self._check_history(history)
        if self.training and self.rotation_reference == AUTO_REFERENCE:
            self._choose_rotation_reference(history, future, future_mask)
        if repeats > 1:
            history, future = history.repeat_interleave(repeats, 0), future.repeat_interleave(repeats, 0)
            future_mask = None if future_mask is None else future_mask.repeat_interleave(repeats, 0)
            extra_cond = None if extra_cond is None else extra_cond.repeat_interleave(repeats, 0)
            delta_cond = None if delta_cond is None else delta_cond.repeat_interleave(repeats, 0)
        if self.training:
            history, noisy = self._noisy_history(history)
        else:
            noisy = torch.zeros(history.shape[0], dtype=torch.bool, device=history.device)
        mask = (
            torch.ones(future.shape[:2], dtype=torch.bool, device=future.device)
            if future_mask is None
            else future_mask.to(torch.bool)
        )
        raw = self.residuals(future, self.reference(history))
        if self.training:
            self._fit_scale(raw, mask, delta_cond, noisy)
        x0 = raw / self._scale(noisy)
        cond = self._condition(history, extra_cond, noisy, delta_cond)
        noise = torch.randn_like(x0)
        t = torch.randint(0, self.scheduler.config.num_train_timesteps, (x0.shape[0],), device=x0.device)
        pred = self.denoiser(self.scheduler.add_noise(x0, noise, t), t, global_cond=cond)
        err = (pred - (noise if self.prediction_type == "epsilon" else x0)).pow(2).mean(-1)
        weight = mask.to(err.dtype)
        return (err * weight).sum() / weight.sum().clamp_min(1.0)

    @torch.no_grad()
    def sample(
        self,
        history: Tensor,
        noise: Tensor | None = None,
        generator: torch.Generator | None = None,
        extra_cond: Tensor | None = None,
        noisy_history: bool = False,
        delta_cond: Tensor | None = None,
    ) -> Tensor:
        """(B, H, 7) future poses (unit, sign-canonical quaternions) from a (B, h, 7) history by DDIM.

        Args:
            noise: (B, H, 6) initial noise (or (B, H, >=6): the first 6 channels are used).
            noisy_history: The history comes from a pose tracker (noise like the training augmentation's)
                rather than exact poses; used only by models trained with history noise.
        """
        self._check_history(history)
        flag = torch.full((history.shape[0],), noisy_history, dtype=torch.bool, device=history.device)
        cond = self._condition(history, extra_cond, flag, delta_cond)
        shape = (history.shape[0], self.horizon, RESIDUAL_DIM)
        x = (
            noise[..., :RESIDUAL_DIM]
            if noise is not None
            else torch.randn(shape, generator=generator, dtype=cond.dtype)
        )
        x = x.to(device=cond.device, dtype=cond.dtype)
        self.scheduler.set_timesteps(self.num_inference_steps)
        for t in self.scheduler.timesteps:
            ts = torch.full((shape[0],), int(t), dtype=torch.long, device=cond.device)
            x = self.scheduler.step(self.denoiser(x, ts, global_cond=cond), t, x, eta=0.0).prev_sample
        return self.apply_residuals(x * self._scale(flag), self.reference(history))
