"""Observation encoders of the affordtraj policy: point cloud (DP3), state, static affordance, trajectory."""

import math

import torch
from torch import Tensor, nn


class AffordTrajPointCloudEncoder(nn.Module):
    """DP3's point encoder: per-point MLP (Linear + LayerNorm + ReLU per layer), max-pool, Linear + LayerNorm.

    Args:
        in_dim: 3 (xyz) or 6 (xyz + rgb).
        hidden_dims: Widths of the per-point MLP, e.g. (64, 128, 256).
        out_dim: Width of the global feature.
    """

    def __init__(self, in_dim: int, hidden_dims: tuple[int, ...], out_dim: int):
        super().__init__()
        layers: list[nn.Module] = []
        prev = in_dim
        for width in hidden_dims:
            layers += [nn.Linear(prev, width), nn.LayerNorm(width), nn.ReLU()]
            prev = width
        self.point_mlp = nn.Sequential(*layers)
        self.projection = nn.Sequential(nn.Linear(prev, out_dim), nn.LayerNorm(out_dim))

    def forward(self, points: Tensor) -> Tensor:
        """points: (B, N, in_dim) -> (B, out_dim)."""
        return self.projection(self.point_mlp(points).max(dim=-2).values)


def make_mlp(in_dim: int, dims: tuple[int, ...]) -> nn.Sequential:
    """Linear layers of widths `dims` with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    prev = in_dim
    for i, width in enumerate(dims):
        layers.append(nn.Linear(prev, width))
        if i < len(dims) - 1:
            layers.append(nn.ReLU())
        prev = width
    return nn.Sequential(*layers)


def sinusoidal_positions(length: int, dim: int) -> Tensor:
    """(length, dim) fixed sinusoidal positional encoding (Vaswani et al.)."""
    position = torch.arange(length, dtype=torch.float32).unsqueeze(1)
    div = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    table = torch.zeros(length, dim)
    table[:, 0::2] = torch.sin(position * div)
    table[:, 1::2] = torch.cos(position * div[: table[:, 1::2].shape[1]])
    return table


class AffordTrajTrajectoryEncoder(nn.Module):
    """Encodes an (H, D) trajectory into one feature: linear embedding, a learnable [CLS] token in front,
    sinusoidal positions (length H + 1), a pre-norm Transformer encoder, the final [CLS] embedding.

    Args:
        in_dim: D, 3 for affordance points, 7 for poses.
        length: H.
        d_model: Transformer width (= output width).
        num_layers, num_heads, ff_dim, dropout: Transformer sizes (GELU activations).
    """

    def __init__(
        self,
        in_dim: int,
        length: int,
        d_model: int,
        num_layers: int,
        num_heads: int,
        ff_dim: int,
        dropout: float,
    ):
        super().__init__()
        self.embed = nn.Linear(in_dim, d_model)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d_model))
        nn.init.normal_(self.cls_token, std=0.02)
        self.register_buffer("positions", sinusoidal_positions(length + 1, d_model), persistent=False)
        layer = nn.TransformerEncoderLayer(
            d_model, num_heads, ff_dim, dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.transformer = nn.TransformerEncoder(layer, num_layers, enable_nested_tensor=False)
        # Pre-norm layers leave their output un-normalized: one final LayerNorm, as in pre-norm ViTs.
        self.norm = nn.LayerNorm(d_model)

    def forward(self, trajectory: Tensor) -> Tensor:
        """trajectory: (B, H, in_dim) -> (B, d_model)."""
        tokens = self.embed(trajectory)
        cls = self.cls_token.expand(tokens.shape[0], -1, -1)
        tokens = torch.cat([cls, tokens], dim=1) + self.positions
        return self.norm(self.transformer(tokens)[:, 0])
