"""Small building blocks shared by the FN-VAE parts: the 2-layer MLP and a resettable LSTM scan."""

from __future__ import annotations

import torch
from torch import nn


def mlp(in_dim: int, hidden: int, out_dim: int, layers: int = 2) -> nn.Sequential:
    """`layers` hidden layers of width `hidden` with ELU, then a linear output."""
    modules: list[nn.Module] = []
    width = in_dim
    for _ in range(layers):
        modules += [nn.Linear(width, hidden), nn.ELU()]
        width = hidden
    modules.append(nn.Linear(width, out_dim))
    return nn.Sequential(*modules)


class EmbedLSTM(nn.Module):
    """A 2-layer MLP embedding followed by an LSTM, stepped with explicit resets.

    This is the history encoder of every inference network of D.4 (2×256 MLP + LSTM 256):
    `scan(x (B, T, in), reset (B, T) bool, h0, c0)` → hidden states `(B, T, H)` and the final
    `(h, c)`; where `reset[:, t]` is True the carry is zeroed before step t (an episode start).
    """

    def __init__(self, in_dim: int, hidden: int, lstm_hidden: int) -> None:
        super().__init__()
        self.embed = nn.Sequential(
            nn.Linear(in_dim, hidden), nn.ELU(), nn.Linear(hidden, hidden), nn.ELU()
        )
        self.cell = nn.LSTMCell(hidden, lstm_hidden)
        self.hidden_size = lstm_hidden

    def scan(
        self, x: torch.Tensor, reset: torch.Tensor, h: torch.Tensor, c: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Run over time; returns `(hs (B, T, H), h_T, c_T)`."""
        e = self.embed(x)
        keep = (~reset).to(e.dtype).unsqueeze(-1)
        outs = []
        for t in range(e.shape[1]):
            h, c = self.cell(e[:, t], (h * keep[:, t], c * keep[:, t]))
            outs.append(h)
        return torch.stack(outs, dim=1), h, c
