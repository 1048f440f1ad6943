"""Factored networks: one small MLP per child variable, run as a few batched einsums.

`FactoredMLP` holds weights of shape `(children, in, hidden)` so that child i computes its output
from `mask_i ⊙ x` only — its masked parents — with its own weights, in one grouped matmul rather
than d Python-level networks. Child i's input is mask_i ⊙ x + (1 − mask_i) ⊙ x̄ (`MaskedInput`):
a parent whose mask entry is 0 is held at its running mean, a constant, hence has no effect.
The mask is either one `(children, in)` matrix for all rows or one per row `(..., children, in)`
(training draws one per step, see `masks.py`).

`FactoredDynamics` is p_γ^o(s_t | s_{t-1}, a_{t-1}, θ^s; C^{s→s}, C^{a→s}, C^{θs→s}) (Eq. A1):
a diagonal Gaussian whose i-th mean and std come from the i-th child network. The same class
models the CF dynamics θ_{j,t} ~ g_j(C^{θ→θ}_j ⊙ θ_{t-1}) (see `change_factors.py`).
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from pixel_fans.model.masks import MaskedInput

MIN_LOG_STD = -5.0
MAX_LOG_STD = 2.0


def bounded_log_std(raw: torch.Tensor) -> torch.Tensor:
    """Map a raw output to a log-std in (MIN_LOG_STD, MAX_LOG_STD), ≈ identity near 0.

    Soft clamps on both sides keep a fresh network near std 1 (raw 0 → log-std ≈ -0.13)."""
    upper = MAX_LOG_STD - F.softplus(MAX_LOG_STD - raw)
    return MIN_LOG_STD + F.softplus(upper - MIN_LOG_STD)


class FactoredMLP(nn.Module):
    """`children` independent 2-hidden-layer MLPs over masked copies of one input vector.

    forward: x `(N, in)`, mask `(children, in)` or `(N, children, in)` → `(N, children, out)`.
    """

    def __init__(self, children: int, in_dim: int, hidden: int, out_dim: int) -> None:
        super().__init__()
        self.children_count, self.in_dim, self.out_dim = children, in_dim, out_dim
        self.w1 = nn.Parameter(torch.empty(children, in_dim, hidden))
        self.b1 = nn.Parameter(torch.zeros(children, hidden))
        self.w2 = nn.Parameter(torch.empty(children, hidden, hidden))
        self.b2 = nn.Parameter(torch.zeros(children, hidden))
        self.w3 = nn.Parameter(torch.empty(children, hidden, out_dim))
        self.b3 = nn.Parameter(torch.zeros(children, out_dim))
        self.inputs = MaskedInput(in_dim)
        for weight in (self.w1, self.w2, self.w3):
            bound = 1.0 / math.sqrt(weight.shape[1])
            nn.init.uniform_(weight, -bound, bound)

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, valid: torch.Tensor | None = None,
        track: bool = True,
    ) -> torch.Tensor:
        """valid `(N,)` bool: rows whose inputs count for the running means (None: all);
        track: False leaves the running means where they are."""
        per_row = mask.dim() == 3 and mask.shape[0] == x.shape[0]
        if x.shape[-1] != self.in_dim or mask.shape[-2:] != (self.children_count, self.in_dim) or (
            mask.dim() != 2 and not per_row
        ):
            raise ValueError(
                f"FactoredMLP got x {tuple(x.shape)} and mask {tuple(mask.shape)}, expected "
                f"(N, {self.in_dim}) and ([N,] {self.children_count}, {self.in_dim})"
            )
        masked = self.inputs(x.unsqueeze(1), mask, valid, track)  # (N, children, in)
        h = F.elu(torch.einsum("nci,cih->nch", masked, self.w1) + self.b1)
        h = F.elu(torch.einsum("nch,chk->nck", h, self.w2) + self.b2)
        return torch.einsum("nch,cho->nco", h, self.w3) + self.b3


class FactoredGaussian(nn.Module):
    """A diagonal Gaussian over `children` variables, each from its masked parents.

    forward: parents `(..., in)`, mask `(children, in)` or `(..., children, in)` → mean, std,
    each `(..., children)`.
    """

    def __init__(self, children: int, in_dim: int, hidden: int) -> None:
        super().__init__()
        self.children_count = children
        self.net = FactoredMLP(children, in_dim, hidden, 2)

    def forward(
        self, parents: torch.Tensor, mask: torch.Tensor, valid: torch.Tensor | None = None,
        compute: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """valid `(...)` bool: rows whose parents are real values (see `MaskedInput`).
        compute `(...)` bool: the only rows whose outputs are read (None: all); the networks run
        on those alone and the others come back as mean 0, std 1. The running means still move
        over every valid row, as if all had run."""
        lead = parents.shape[:-1]
        flat = parents.reshape(-1, parents.shape[-1])
        if mask.dim() > 2:
            mask = mask.expand(*lead, *mask.shape[-2:]).reshape(-1, *mask.shape[-2:])
        rows = None if valid is None else valid.expand(lead).reshape(-1)
        if compute is None:
            mean, std = _mean_std(self.net(flat, mask, rows))
        else:
            self.net.inputs.track(flat, rows)
            index = compute.expand(lead).reshape(-1).nonzero().squeeze(-1)
            part = self.net(flat[index], mask[index] if mask.dim() > 2 else mask, track=False)
            part_mean, part_std = _mean_std(part)
            shape = (flat.shape[0], self.children_count)
            mean = part_mean.new_zeros(shape).index_copy(0, index, part_mean)
            std = part_std.new_ones(shape).index_copy(0, index, part_std)
        return mean.reshape(*lead, -1), std.reshape(*lead, -1)


def _mean_std(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A factored head's `(N, children, 2)` output → mean, bounded std, each `(N, children)`."""
    return out[..., 0], bounded_log_std(out[..., 1]).exp()


class FactoredDynamics(nn.Module):
    """p_γ^o(s_t | s_{t-1}, a_{t-1}, θ^s): child s_i sees C^{s→s}_i, C^{a→s}_i, C^{θs→s}_i parents.

    forward: s_prev `(..., d)`, a_prev `(..., m)`, theta_s `(..., p)` and the three masks →
    mean, std `(..., d)`.
    """

    def __init__(self, state_dim: int, action_dim: int, theta_dim: int, hidden: int) -> None:
        super().__init__()
        self.state_dim = state_dim
        self.gaussian = FactoredGaussian(state_dim, state_dim + action_dim + theta_dim, hidden)

    def forward(
        self,
        s_prev: torch.Tensor,
        a_prev: torch.Tensor,
        theta_s: torch.Tensor,
        masks: dict[str, torch.Tensor],
        valid: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """valid `(...)` bool: rows with a real s_{t-1} (an episode's first has zeros)."""
        parents = torch.cat([s_prev, a_prev, theta_s], dim=-1)
        mask = torch.cat([masks["s_to_s"], masks["a_to_s"], masks["theta_s_to_s"]], dim=-1)
        return self.gaussian(parents, mask, valid)
