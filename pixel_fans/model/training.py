"""Updating the FN-VAE (Alg. A1) with non-finite updates skipped, on replay windows that start as
acting's steps did.

Train as you act: acting filters one θ chain through the whole run (`agent.perception`), so past
the first episode every step's posterior is conditioned on a θ_{m-1}. A training window starts
from the θ chain that acting carried into it (`chain_carry`, from the θ the replay stores), and,
with `burn_in`, runs the model without gradient over the slots before it, so that its history
LSTMs enter the window as acting's did.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch

from pixel_fans.model.fnvae import FNVAE
from pixel_fans.model.objective import fnvae_loss
from pixel_fans.model.types import Carry

SEQUENCE_KEYS = ("obs", "action", "reward", "is_first", "change_point", "is_last")
MATE_KEYS = ("mate_obs", "mate_prev_obs", "mate_action", "mate_prev_action", "mate_reward",
             "mate_has_prev", "mate_acted", "mate_anchor")
"""A window's segment mates (`ReplayBuffer.sample_sequences(mates=K)`), where drawn."""
THETA_CHAIN = ("theta_s", "theta_r", "theta_s_prev", "theta_r_prev", "has_theta", "has_prev")
"""The `Carry` fields of the θ chain."""


def to_model_batch(sample: Mapping[str, np.ndarray], device: torch.device
                   ) -> dict[str, torch.Tensor]:
    """A replay `sample_sequences` dict as the FN-VAE's batch (`pixel_fans.model.batch`)."""
    keys = SEQUENCE_KEYS + tuple(key for key in MATE_KEYS if key in sample)
    batch = {key: torch.as_tensor(np.asarray(sample[key])) for key in keys}
    for key in ("is_first", "change_point", "is_last", "mate_has_prev", "mate_acted"):
        if key in batch:
            batch[key] = batch[key].bool()
    if batch["obs"].dtype != torch.uint8:
        batch["obs"] = batch["obs"].float()
    for key in ("action", "reward", "mate_obs", "mate_prev_obs", "mate_action",
                "mate_prev_action", "mate_reward"):
        if key in batch:
            batch[key] = batch[key].float()
    return {key: value.to(device) for key, value in batch.items()}


def chain_carry(model: FNVAE, sample: Mapping[str, np.ndarray], device: torch.device
                ) -> Carry | None:
    """A fresh carry (history LSTMs at zero) holding the θ chain of a replay window sample
    (`ReplayBuffer.sample_sequences`' `chain_*` arrays); None when the sample has none."""
    if "chain_theta_s" not in sample:
        return None

    def tensor(key: str) -> torch.Tensor:
        return torch.as_tensor(np.asarray(sample[key]), device=device)

    carry = model.initial_carry(len(sample["chain_has_theta"]), device)
    return carry._replace(**{key: tensor(f"chain_{key}").to(getattr(carry, key).dtype)
                             for key in THETA_CHAIN})


def burn_in_carry(model: FNVAE, batch: Mapping[str, torch.Tensor], chain: Carry | None,
                  steps: int) -> tuple[dict[str, torch.Tensor], Carry | None]:
    """The batch without its first `steps` steps, and the carry the window starts from: the
    history LSTMs, last state, action and reward after the model ran over those steps without
    gradient and with posterior means, as acting runs (R2D2's burn-in), with the θ chain of
    `chain` (acting's at the window start: the burn-in's own θ would come from a history cut
    short where it began mid-episode)."""
    if not steps:
        return dict(batch), chain
    training = model.training
    model.eval()
    with torch.no_grad():
        _, carry = model.observe({key: value[:, :steps] for key, value in batch.items()
                                  if key not in MATE_KEYS})
    model.train(training)
    if chain is not None:
        carry = carry._replace(**{key: getattr(chain, key) for key in THETA_CHAIN})
    return {key: value if key in MATE_KEYS else value[:, steps:]
            for key, value in batch.items()}, carry


class ModelUpdater:
    """Adam on the FN-VAE's parameter groups; skips (and counts) non-finite updates."""

    def __init__(self, model: FNVAE, bf16: bool = False) -> None:
        self.model = model
        self.bf16 = bf16
        """Compute the loss under bf16 autocast (the weights, gradients and Adam stay fp32)."""
        # fused: one kernel over every tensor (the per-tensor loop took 0.5 ms of Python each)
        self.optimizer = torch.optim.Adam(model.param_groups(), fused=True)
        for group in self.optimizer.param_groups:  # saved with the optimiser, so resumes keep it
            group["initial_lr"] = group["lr"]
        self.updates = 0
        self.skipped_in_row = 0
        self.skipped_total = 0

    def update(self, batch: Mapping[str, torch.Tensor], carry: Carry | None = None,
               burn_in: int = 0) -> dict[str, float]:
        """One gradient step on `batch` from `carry` (None: a fresh one); the first `burn_in`
        steps of each sequence only move the carry (no gradient, posterior means, as acting).
        Returns `loss/<term>` values (or `model/skipped` when skipped)."""
        device = next(self.model.parameters()).device.type
        with torch.autocast(device, dtype=torch.bfloat16, enabled=self.bf16):
            batch, carry = burn_in_carry(self.model, batch, carry, burn_in)
            self.model.train()
            output = fnvae_loss(self.model, batch, carry)
        total = output.total.float()
        self.optimizer.zero_grad(set_to_none=True)
        if torch.isfinite(total):
            total.backward()
            norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(),
                                                  self.model.config.grad_clip_norm)
        else:
            norm = torch.tensor(math.nan)
        if not (torch.isfinite(total) and torch.isfinite(norm)):
            self.optimizer.zero_grad(set_to_none=True)
            self.skipped_in_row += 1
            self.skipped_total += 1
            return {"model/skipped_updates": float(self.skipped_total)}
        self.optimizer.step()
        self.updates += 1
        self.skipped_in_row = 0
        values = {f"loss/{name}": float(term.detach()) for name, term in output.terms.items()}
        values["loss/total"] = float(total.detach())
        return values

    def scale_learning_rates(self, factor: float) -> None:
        """Every group's learning rate ← its initial one × `factor` (a decay schedule)."""
        for group in self.optimizer.param_groups:
            group["lr"] = group["initial_lr"] * factor

    def state_dict(self) -> dict[str, object]:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "updates": self.updates, "skipped_total": self.skipped_total}

    def load_state_dict(self, state: Mapping[str, object]) -> None:
        self.model.load_state_dict(state["model"])  # type: ignore[arg-type]
        self.optimizer.load_state_dict(state["optimizer"])  # type: ignore[arg-type]
        self.updates = int(state["updates"])  # type: ignore[call-overload]
        self.skipped_total = int(state["skipped_total"])  # type: ignore[call-overload]
