"""Decoders of the FN-VAE: observation p_α1, observation prediction p_α2, reward p_β1 and p_β2.

Masked inputs are c ⊙ x + (1 − c) ⊙ x̄ with x̄ the parent's running mean (`masks.MaskedInput`).

- `ObservationDecoder` p_α1(o_t | c^{s→o} ⊙ s_t) (Eq. A8): the transposed CNN in pixel mode;
  the identity in symbolic mode (the state is the observation, so there is nothing to decode).
- `ObservationPredictor` p_α2 (Eq. A3 / A9): a 2×512 MLP from (s_t, a_t, θ^s_t) to the next
  state's mean and std. Symbolic mode scores s_{t+1} with it directly; pixel mode decodes its mean
  with the observation decoder to predict o_{t+1}. a_t is an input although Eq. A9 omits it: o_{t+1}
  depends on a_t by Eq. A1.
- `RewardDecoder` p_β1(r_t | c^{s→r} ⊙ s_t, c^{a→r} ⊙ a_t, θ^r_t) (Eq. A2 / A4), θ^r fully
  connected (B.3); `RewardPredictor` p_β2(r_{t+1} | s_t, a_t, a_{t+1}, θ^r_t) (Eq. A4 / A10,
  unmasked). Rewards are Gaussian in normalised units; both heads output a mean and a bounded
  learned std (a fixed unit std makes the reward too weak a signal to keep its true parents),
  unless `learned_reward_std` is False, when the std is `reward_std`.
"""

from __future__ import annotations

import torch
from torch import nn

from pixel_fans.encoders.cnn import ConvDecoder
from pixel_fans.model.config import FNVAEConfig, ModelDims
from pixel_fans.model.factored import bounded_log_std
from pixel_fans.model.masks import MaskedInput
from pixel_fans.model.nets import mlp


class ObservationDecoder(nn.Module):
    """states `(..., d)` → observations: frames `(..., k, H, W, 3)` in [-0.5, 0.5], or states."""

    def __init__(self, dims: ModelDims, config: FNVAEConfig) -> None:
        super().__init__()
        self.pixels = dims.pixels
        self.inputs = MaskedInput(dims.state_dim)
        self.net: nn.Module = (
            ConvDecoder(
                dims.state_dim, dims.frame_stack, dims.image_size,
                config.cnn_filters, config.cnn_kernels,
            )
            if dims.pixels
            else nn.Identity()
        )

    def forward(self, states: torch.Tensor, masks: dict[str, torch.Tensor]) -> torch.Tensor:
        if not self.pixels:
            return states
        return self.net(self.inputs(states, masks["s_to_o"][..., 0, :]))


class ObservationPredictor(nn.Module):
    """(s_t, a_t, θ^s_t) → mean, std of s_{t+1}, each `(..., d)` (p_α2)."""

    def __init__(self, dims: ModelDims, config: FNVAEConfig) -> None:
        super().__init__()
        in_dim = dims.state_dim + dims.action_dim + dims.theta_s_dim
        self.net = mlp(in_dim, config.decoder_hidden, 2 * dims.state_dim)

    def forward(
        self, states: torch.Tensor, actions: torch.Tensor, theta_s: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw = self.net(torch.cat([states, actions, theta_s], -1)).chunk(2, -1)
        return mean, bounded_log_std(raw).exp()


class _GaussianReward(nn.Module):
    """An MLP with a (mean, std) reward head; std fixed when `learned_reward_std` is False."""

    def __init__(self, in_dim: int, config: FNVAEConfig) -> None:
        super().__init__()
        self.fixed_std = None if config.learned_reward_std else config.reward_std
        self.net = mlp(in_dim, config.decoder_hidden, 2)

    def head(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw = self.net(x).unbind(-1)
        if self.fixed_std is not None:
            return mean, torch.full_like(mean, self.fixed_std)
        return mean, bounded_log_std(raw).exp()


class RewardDecoder(_GaussianReward):
    """p_β1: (c^{s→r} ⊙ s_t, c^{a→r} ⊙ a_t, θ^r_t) → reward mean, std `(...)`."""

    def __init__(self, dims: ModelDims, config: FNVAEConfig) -> None:
        super().__init__(dims.state_dim + dims.action_dim + dims.theta_r_dim, config)
        self.states_in = MaskedInput(dims.state_dim)
        self.actions_in = MaskedInput(dims.action_dim)

    def forward(
        self,
        states: torch.Tensor,
        actions: torch.Tensor,
        theta_r: torch.Tensor,
        masks: dict[str, torch.Tensor],
        valid: torch.Tensor | None = None,
        track: bool = True,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """valid `(...)` bool: rows with a real action, not padding (None: all); track: whether
        this pass moves the masked inputs' running means (not for extra scoring passes)."""
        s = self.states_in(states, masks["s_to_r"][..., 0, :], track=track)
        a = self.actions_in(actions, masks["a_to_r"][..., 0, :], valid, track)
        x = torch.cat([s, a, theta_r], -1)
        return self.head(x)


class RewardPredictor(_GaussianReward):
    """p_β2: (s_t, a_t, a_{t+1}, θ^r_t) → mean, std of r_{t+1} `(...)`."""

    def __init__(self, dims: ModelDims, config: FNVAEConfig) -> None:
        super().__init__(dims.state_dim + 2 * dims.action_dim + dims.theta_r_dim, config)

    def forward(
        self,
        states: torch.Tensor,
        actions: torch.Tensor,
        next_actions: torch.Tensor,
        theta_r: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return self.head(torch.cat([states, actions, next_actions, theta_r], -1))
