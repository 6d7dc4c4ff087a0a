"""A PointNet-style encoder of point clouds, as 3D Diffusion Policy's (Ze et al. 2024): a shared
per-point MLP (Linear, LayerNorm, ReLU), a max over the points that skips empty slots, and a
projection with LayerNorm. Shared by the MLP and the Diffusion Policy: `StepEncoder` turns
each observation step of a `pst.transforms.point_clouds.PointCloudSpace` input (proprioception,
then `N` slots of coordinates, class channels and a mask) into proprioception and a cloud
feature.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

if TYPE_CHECKING:
    from pst.policies.config import PolicyConfig


class PointNetEncoder(nn.Module):
    """`(B, N, C_in)` points and their `(B, N)` mask to `(B, out_dim)` features.

    A cloud without any point (every slot empty, as a crop far from everything leaves it)
    pools to zeros, so the projection then sees a fixed "nothing seen" input.
    """

    def __init__(self, in_dim: int, widths: tuple[int, ...], out_dim: int):
        super().__init__()
        if in_dim < 1 or out_dim < 1 or not widths or min(widths) < 1:
            raise ValueError(f"in_dim, widths, out_dim: expected sizes >= 1, got {in_dim}, {widths}, {out_dim}")
        layers: list[nn.Module] = []
        width = in_dim
        for w in widths:
            layers += [nn.Linear(width, w), nn.LayerNorm(w), nn.ReLU()]
            width = w
        self.point_mlp = nn.Sequential(*layers)
        self.projection = nn.Sequential(nn.Linear(width, out_dim), nn.LayerNorm(out_dim))
        self.out_dim = out_dim

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if points.ndim != 3 or mask.shape != points.shape[:2]:
            raise ValueError(
                f"points, mask: expected (B, N, C) and (B, N), got {tuple(points.shape)}, {tuple(mask.shape)}"
            )
        h = self.point_mlp(points)
        valid = mask.bool()
        h = h.masked_fill(~valid[..., None], float("-inf")).amax(dim=1)
        h = torch.where(valid.any(dim=1, keepdim=True), h, torch.zeros_like(h))
        return self.projection(h)


class StepEncoder(nn.Module):
    """`(B, T_X * step_dim)` flat cloud-space inputs to `(B, T_X, proprio_dim + out_dim)`: each
    step's proprioception followed by its cloud's feature (one `PointNetEncoder` for all steps).

    The slots' last channel is the mask (raw 0/1: the normaliser leaves it as it is); the others
    are the encoder's input.
    """

    def __init__(
        self, history: int, step_dim: int, n_points: int, channels: int, widths: tuple[int, ...], out_dim: int
    ):
        super().__init__()
        self.history, self.n_points, self.channels = history, n_points, channels
        self.proprio_dim = step_dim - n_points * channels
        if n_points < 1 or channels < 2 or self.proprio_dim < 0:
            raise ValueError(
                f"n_points, channels: {n_points} slots of {channels} values do not fit a step of {step_dim} features"
            )
        self.encoder = PointNetEncoder(channels - 1, widths, out_dim)
        self.out_dim = self.proprio_dim + out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        steps = x.view(b * self.history, -1)
        cloud = steps[:, self.proprio_dim :].reshape(b * self.history, self.n_points, self.channels)
        feature = self.encoder(cloud[..., :-1], cloud[..., -1] > 0.5)
        return torch.cat([steps[:, : self.proprio_dim], feature], dim=1).view(b, self.history, self.out_dim)


def step_encoder(config: PolicyConfig, d_in: int) -> StepEncoder | None:
    """The PointNet encoder of each observation step when `config` takes a point cloud, else None."""
    if not config.cloud_points:
        return None
    if d_in % config.history:
        raise ValueError(f"d_in: expected a multiple of history={config.history} (step-major features), got {d_in}")
    return StepEncoder(
        config.history,
        d_in // config.history,
        config.cloud_points,
        config.cloud_channels,
        config.encoder_widths,
        config.encoder_dim,
    )
