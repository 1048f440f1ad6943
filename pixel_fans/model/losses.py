"""The densities and penalties the FN-VAE objective is made of (`model/objective.py` sums them).

Pure functions of tensors: Gaussian NLL and KL, the smoothness penalties of Eq. A7 and C.5, and
the masked means that keep padding out of every term.
"""

from __future__ import annotations

import math

import torch

HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def gaussian_nll(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor | float) -> torch.Tensor:
    """Elementwise −log N(x; mean, std²)."""
    std_t = torch.as_tensor(std, dtype=mean.dtype, device=mean.device)
    return 0.5 * ((x - mean) / std_t) ** 2 + torch.log(std_t) + HALF_LOG_2PI


def gaussian_nll_sum(x: torch.Tensor, mean: torch.Tensor, std: float, start_dim: int
                     ) -> torch.Tensor:
    """Σ over the dims from `start_dim` of −log N(x; mean, std²) for a fixed std: two passes
    over the elements instead of five (it scores every pixel of the decoded frames)."""
    squared = (x - mean).square().flatten(start_dim).sum(-1)
    count = math.prod(x.shape[start_dim:])
    return squared * (0.5 / std**2) + count * (math.log(std) + HALF_LOG_2PI)


def gaussian_kl(
    mean_q: torch.Tensor, std_q: torch.Tensor, mean_p: torch.Tensor, std_p: torch.Tensor
) -> torch.Tensor:
    """Elementwise KL(N(mean_q, std_q²) ‖ N(mean_p, std_p²))."""
    var_ratio = (std_q / std_p) ** 2
    return 0.5 * (var_ratio + ((mean_q - mean_p) / std_p) ** 2 - 1.0 - torch.log(var_ratio))


def smoothness(theta: torch.Tensor, kind: str, window: int = 2, beta: float = 0.98) -> torch.Tensor:
    """Per-step-pair mean of ‖θ_t − target_t‖_1 for θ `(B, T, p)`.

    plain (Eq. A7): target θ_{t-1}; ma (C.5): the mean of the previous `window` values (fewer at
    the start); ema (C.5): βθ_{t-1} + (1-β)v_{t-2} = v_{t-1}, with v_t = βθ_t + (1-β)v_{t-1}, v = 0
    before the first step.
    """
    steps = theta.shape[1]
    if steps < 2:
        return theta.new_zeros(())
    if kind == "plain":
        target = theta[:, :-1]
    elif kind == "ma":
        csum = torch.cat([torch.zeros_like(theta[:, :1]), theta.cumsum(1)], 1)
        ends = torch.arange(1, steps, device=theta.device)
        starts = (ends - window).clamp_min(0)
        target = (csum[:, ends] - csum[:, starts]) / (ends - starts).unsqueeze(-1).to(theta.dtype)
    elif kind == "ema":
        v = torch.zeros_like(theta[:, 0])
        targets = []
        for t in range(steps - 1):
            v = beta * theta[:, t] + (1.0 - beta) * v
            targets.append(v)
        target = torch.stack(targets, 1)
    else:
        raise ValueError(f"unknown smoothness kind {kind!r}")
    return (theta[:, 1:] - target).abs().sum(-1).mean()


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of `values` `(B, T)` over the True entries of `mask` (0 when there are none)."""
    weight = mask.to(values.dtype)
    return (values * weight).sum() / weight.sum().clamp_min(1.0)


def kl_rate(kl: torch.Tensor, rows: torch.Tensor, free_nats: float) -> torch.Tensor:
    """Sum of per-step KLs `(B, T)` over `rows`, divided by B·T."""
    if free_nats > 0:
        kl = kl.clamp_min(free_nats)
    return (kl * rows.to(kl.dtype)).sum() / rows.numel()
