"""Change segments: stepping the θ posterior through change points, and holding θ within them.

`change_point[b, t]` starts a new segment (θ may change there). `filter_factors` walks the steps;
at each change point θ_{m-1} ← the last value of the segment that just ended, and every step's
posterior q(θ_m | θ_{m-1}, τ_{0:t}) is conditioned on it. `hold` gives every step its segment's
value at the segment's last step (Alg. A2: θ held between change points).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch


class Posterior(Protocol):
    """What `filter_factors` needs from an inference network."""

    def posterior(
        self, h: torch.Tensor, theta_prev: torch.Tensor, has_prev: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]: ...


@dataclass
class FactorTrack:
    """The filtered posterior of one θ group over a sequence (all `(B, T, p)` unless noted)."""

    mean: torch.Tensor
    """Filtered posterior mean μ_t (uses the history up to step t only)."""
    std: torch.Tensor
    """Filtered posterior std σ_t."""
    sample: torch.Tensor
    """θ drawn at each step (the mean in eval mode)."""
    prev: torch.Tensor
    """θ_{m-1}: the previous segment's value each step conditioned on."""
    has_prev: torch.Tensor
    """`(B, T)` bool: whether `prev` exists (else the prior is N(0, I))."""
    last: torch.Tensor
    """`(B, p)`: the last step's θ (the carry's current value)."""
    last_prev: torch.Tensor
    """`(B, p)`: the last step's θ_{m-1}."""
    last_has_prev: torch.Tensor
    """`(B,)` bool."""


def filter_factors(
    inference: Posterior,
    hs: torch.Tensor,
    change_point: torch.Tensor,
    theta_cur: torch.Tensor,
    has_cur: torch.Tensor,
    theta_prev: torch.Tensor,
    has_prev: torch.Tensor,
    sample: bool,
) -> FactorTrack:
    """Step through the segments (see the module docstring).

    hs `(B, T, H)` LSTM states; change_point `(B, T)` bool; the carry: theta_cur / theta_prev
    `(B, p)` and has_cur / has_prev `(B,)` bool.
    """
    means, stds, samples, prevs, flags = [], [], [], [], []
    for t in range(hs.shape[1]):
        cp = change_point[:, t]
        theta_prev = torch.where(cp.unsqueeze(-1), theta_cur, theta_prev)
        has_prev = torch.where(cp, has_cur, has_prev)
        mean, std = inference.posterior(hs[:, t], theta_prev, has_prev)
        theta_cur = mean + std * torch.randn_like(std) if sample else mean
        has_cur = torch.ones_like(has_cur)
        means.append(mean)
        stds.append(std)
        samples.append(theta_cur)
        prevs.append(theta_prev)
        flags.append(has_prev)
    return FactorTrack(
        mean=torch.stack(means, 1),
        std=torch.stack(stds, 1),
        sample=torch.stack(samples, 1),
        prev=torch.stack(prevs, 1),
        has_prev=torch.stack(flags, 1),
        last=theta_cur,
        last_prev=theta_prev,
        last_has_prev=has_prev,
    )


def segment_end_index(change_point: torch.Tensor) -> torch.Tensor:
    """`(B, T)` bool change points → `(B, T)` index of the last step of each step's segment.

    A segment ends at step t when t is the last step or a change point follows at t + 1.
    """
    _, steps = change_point.shape
    idx = torch.arange(steps, device=change_point.device).expand_as(change_point)
    is_end = torch.ones_like(change_point)
    is_end[:, :-1] = change_point[:, 1:]
    candidates = torch.where(is_end, idx, torch.full_like(idx, steps))
    return candidates.flip(1).cummin(1).values.flip(1)


def segment_end_mask(change_point: torch.Tensor) -> torch.Tensor:
    """`(B, T)` bool: True at the last step of each segment."""
    is_end = torch.ones_like(change_point)
    is_end[:, :-1] = change_point[:, 1:]
    return is_end


def hold(values: torch.Tensor, end_index: torch.Tensor) -> torch.Tensor:
    """values `(B, T, p)` → each step takes its segment's last value (θ held, Alg. A2)."""
    return torch.gather(values, 1, end_index.unsqueeze(-1).expand_as(values))
