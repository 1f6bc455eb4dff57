"""The 1D conditional U-Net with FiLM, taken from LeRobot's diffusion policy by import.

LeRobot's `DiffusionConditionalUnet1d` reads its sizes from a `DiffusionConfig`; `UnetSpec` carries
exactly the fields it reads, so the same network serves the action model (and, later, the pose
trajectory model) at any width without building a whole DiffusionConfig.
"""

from dataclasses import dataclass

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.modeling_diffusion import DiffusionConditionalUnet1d
from torch import nn


@dataclass
class UnetSpec:
    """The fields `DiffusionConditionalUnet1d` reads from its config.

    Attributes:
        input_dim: Channels of the denoised sequence (action dimension A, or 7 for poses).
        down_dims: Widths of the U-Net stages.
        kernel_size: Convolution kernel size.
        n_groups: GroupNorm groups.
        diffusion_step_embed_dim: Width of the sinusoidal step embedding.
        use_film_scale_modulation: FiLM with scale and bias (True) or bias only.
        gradient_checkpointing: Recompute activations in the backward pass.
    """

    input_dim: int
    down_dims: tuple[int, ...]
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int = 128
    use_film_scale_modulation: bool = True
    gradient_checkpointing: bool = False

    @property
    def action_feature(self) -> PolicyFeature:
        return PolicyFeature(type=FeatureType.ACTION, shape=(self.input_dim,))


def make_conditional_unet(spec: UnetSpec, global_cond_dim: int) -> nn.Module:
    """A FiLM-conditioned 1D U-Net: forward(x (B, T, D), timestep (B,), global_cond (B, C)) -> (B, T, D)."""
    return DiffusionConditionalUnet1d(spec, global_cond_dim=global_cond_dim)
