"""The batch interface of the FN-VAE: keys, shapes, checks and the one-step shift.

A batch is a dict of tensors over B sequences of T steps. Row t holds what happened at step t:

    obs          (B, T, k, H, W, 3) uint8 | (B, T, d) float   o_t, the observation at step t
    action       (B, T, m) float                               a_t, taken after seeing o_t
    reward       (B, T) float                                  r_t, received for a_t
    is_first     (B, T) bool                                   o_t starts an episode (after reset)
    change_point (B, T) bool                                   θ may differ from step t-1's

`change_point` is True at every step for continuous change, at episode starts for across-episode
change and every `change_interval` steps (and at episode starts) for within-episode change, as the
env's `FactorSchedule.changes_at` says. Transitions s_{t-1} → s_t are scored only where
`is_first[t]` is False; the last observation after an episode's final action need not be stored.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from pixel_fans.model.config import ModelDims

BATCH_KEYS = ("obs", "action", "reward", "is_first", "change_point")


def check_batch(batch: Mapping[str, torch.Tensor], dims: ModelDims) -> tuple[int, int]:
    """Raise a `ValueError` that says what to fix unless `batch` matches `dims`; return (B, T)."""
    missing = [key for key in BATCH_KEYS if key not in batch]
    if missing:
        raise ValueError(f"batch lacks {missing}; an FN-VAE batch has keys {BATCH_KEYS}")
    obs = batch["obs"]
    if obs.ndim < 3:
        raise ValueError(f"obs has shape {tuple(obs.shape)}; expected (B, T, *{dims.obs_shape})")
    b, t = obs.shape[:2]
    want = {
        "obs": (b, t, *dims.obs_shape),
        "action": (b, t, dims.action_dim),
        "reward": (b, t),
        "is_first": (b, t),
        "change_point": (b, t),
    }
    for key, shape in want.items():
        if tuple(batch[key].shape) != shape:
            raise ValueError(
                f"batch[{key!r}] has shape {tuple(batch[key].shape)}, expected {shape} "
                f"(B={b}, T={t}; see pixel_fans.model.batch for the layout)"
            )
    if dims.pixels and obs.dtype != torch.uint8:
        raise ValueError(f"pixel obs must be uint8 frames, got {obs.dtype}")
    for key in ("is_first", "change_point"):
        if batch[key].dtype != torch.bool:
            raise ValueError(f"batch[{key!r}] must be bool, got {batch[key].dtype}")
    return b, t


def shift_previous(
    x: torch.Tensor, first: torch.Tensor, carried: torch.Tensor
) -> torch.Tensor:
    """x `(B, T, ...)` → x_{t-1} per step; step 0 takes `carried` `(B, ...)`; 0 where `first`."""
    shifted = torch.cat([carried.unsqueeze(1), x[:, :-1]], dim=1)
    keep = (~first).to(x.dtype).reshape(*first.shape, *([1] * (x.ndim - 2)))
    return shifted * keep
