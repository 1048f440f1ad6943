"""The batch interface of the FN-VAE: keys, shapes, checks and the one-step shift.

A batch is a dict of tensors over B sequences of T steps. Row t holds what happened at step t:

    obs          (B, T, k, H, W, 3) uint8 | (B, T, d) float   o_t, the observation at step t
    action       (B, T, m) float                               a_t, taken after seeing o_t
    reward       (B, T) float                                  r_t, received for a_t
    is_first     (B, T) bool                                   o_t starts an episode (after reset)
    change_point (B, T) bool                                   θ may differ from step t-1's
    is_last      (B, T) bool, optional                         o_t ends an episode: a_t, r_t are
                                                               padding (absent: no padding)

Optionally, K segment mates per sequence (`FNVAEConfig.segment_mates`, symbolic only): steps j
of the change segment of the sequence's step `mate_anchor`, each with the step before it:

    mate_anchor                    (B, K) int64      the step (0..T-1) whose segment j is in
    mate_obs, mate_prev_obs        (B, K, d) float   o_j and o_{j-1}
    mate_action, mate_prev_action  (B, K, m) float   a_j and a_{j-1}
    mate_reward                    (B, K) float      r_j
    mate_has_prev, mate_acted      (B, K) bool       o_{j-1} is the same episode's; a_j, r_j real

`change_point` is True at every step for continuous change, at episode starts for across-episode
change and every `change_interval` steps (and at episode starts) for within-episode change, as the
env's `FactorSchedule.changes_at` says. Transitions s_{t-1} → s_t are scored only where
`is_first[t]` is False. The last observation after an episode's final action need not be stored;
where it is (the replay's layout), `is_last` marks it, and no loss term or normalisation
statistic reads its padded action and reward (`valid_actions`).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from pixel_fans.model.config import ModelDims

BATCH_KEYS = ("obs", "action", "reward", "is_first", "change_point")
OPTIONAL_KEYS = ("is_last",)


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
    if "is_last" in batch and tuple(batch["is_last"].shape) != (b, t):
        raise ValueError(f"batch['is_last'] has shape {tuple(batch['is_last'].shape)}, expected "
                         f"{(b, t)} (B={b}, T={t}; see pixel_fans.model.batch for the layout)")
    for key in ("is_first", "change_point", *(k for k in OPTIONAL_KEYS if k in batch)):
        if batch[key].dtype != torch.bool:
            raise ValueError(f"batch[{key!r}] must be bool, got {batch[key].dtype}")
    return b, t


def valid_actions(batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """`(B, T)` bool: rows whose action and reward are real, not an episode's final padding."""
    is_last = batch.get("is_last")
    return torch.ones_like(batch["is_first"]) if is_last is None else ~is_last


def shift_previous(
    x: torch.Tensor, first: torch.Tensor, carried: torch.Tensor
) -> torch.Tensor:
    """x `(B, T, ...)` → x_{t-1} per step; step 0 takes `carried` `(B, ...)`; 0 where `first`."""
    shifted = torch.cat([carried.unsqueeze(1), x[:, :-1]], dim=1)
    keep = (~first).to(x.dtype).reshape(*first.shape, *([1] * (x.ndim - 2)))
    return shifted * keep
