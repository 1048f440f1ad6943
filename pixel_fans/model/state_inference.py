"""State inference q_φ^o(s_t | τ_{0:t}, θ^s) for pixel observations (D.3, Fig. A10).

An LSTM (D.4: the same 2×256 MLP + LSTM 256 as CF inference) reads [features(o_t), a_{t-1},
r_{t-1}] and resets at episode starts; a linear head on [h_t, θ^s_t] gives the diagonal Gaussian
posterior of the d latent state features. In symbolic mode there is no state inference: the state
is observed, and `FNVAE.infer_states` returns it (normalised) with zero std.
"""

from __future__ import annotations

import torch
from torch import nn

from pixel_fans.model.factored import bounded_log_std
from pixel_fans.model.nets import EmbedLSTM


class StateInference(nn.Module):
    """q_φ^o: history LSTM then head([h_t, θ^s_t]) → mean, std `(B, T, d)`."""

    def __init__(
        self, in_dim: int, hidden: int, lstm_hidden: int, state_dim: int, theta_dim: int
    ) -> None:
        super().__init__()
        self.history = EmbedLSTM(in_dim, hidden, lstm_hidden)
        self.head = nn.Linear(lstm_hidden + theta_dim, 2 * state_dim)

    def posterior(
        self, hs: torch.Tensor, theta_s: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """hs `(..., H)`, theta_s `(..., p)` → mean, std `(..., d)`."""
        mean, raw = self.head(torch.cat([hs, theta_s], dim=-1)).chunk(2, dim=-1)
        return mean, bounded_log_std(raw).exp()
