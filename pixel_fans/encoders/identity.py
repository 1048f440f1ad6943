"""The identity encoder for symbolic states: the CNN's place when the state is observed.

It applies one fixed affine normalisation, `(x - loc) / scale` per dimension (identity until
`set_stats` is called, e.g. with the mean and standard deviation of the model-initialisation
data), because state dimensions of the tasks differ by orders of magnitude. Its buffers travel in
the model's `state_dict`, so a checkpoint keeps the normalisation it was trained with.
"""

from __future__ import annotations

import torch
from torch import nn


class IdentityEncoder(nn.Module):
    """float states `(..., d)` → normalised states `(..., d)` (the features are the state)."""

    loc: torch.Tensor
    scale: torch.Tensor

    def __init__(self, state_dim: int) -> None:
        super().__init__()
        self.state_dim = state_dim
        self.feature_dim = state_dim
        self.register_buffer("loc", torch.zeros(state_dim))
        self.register_buffer("scale", torch.ones(state_dim))

    def set_stats(self, loc: torch.Tensor, scale: torch.Tensor, min_scale: float = 1e-2) -> None:
        """Fix the normalisation. A dimension that was constant (scale < 1e-6, or NaN) keeps
        scale 1 rather than blowing up the first change it ever shows; others are floored at
        `min_scale`."""
        scale = torch.nan_to_num(scale.reshape(self.state_dim), nan=0.0)
        scale = torch.where(scale < 1e-6, torch.ones_like(scale), scale.clamp_min(min_scale))
        self.loc.copy_(torch.nan_to_num(loc.reshape(self.state_dim)))
        self.scale.copy_(scale)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        if states.shape[-1] != self.state_dim or states.dtype == torch.uint8:
            raise ValueError(
                f"states have shape {tuple(states.shape)} {states.dtype}, expected float "
                f"(..., {self.state_dim}); pixel observations need a pixel EnvSpec"
            )
        return (states.to(self.loc.dtype) - self.loc) / self.scale

    def denormalize(self, states: torch.Tensor) -> torch.Tensor:
        """Normalised states back to the env's units."""
        return states * self.scale + self.loc
