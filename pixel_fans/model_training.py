"""Building the FN-VAE for a run, updating it (Alg. A1) with non-finite updates skipped, and
labelling a replay with what it infers.

Train as you act: acting filters one θ chain through the whole run (`acting.Perception`), so past
the first episode every step's posterior is conditioned on a θ_{m-1}. A training window starts
from the θ chain that acting carried into it (`chain_carry`, from the θ the replay stores), and,
with `burn_in`, runs the model without gradient over the slots before it, so that its history
LSTMs enter the window as acting's did. The replay's θ are what acting inferred; `relabel_replay`
replaces them with what the current model infers, in one filtering pass in write order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import torch

from pixel_fans.agent import ReplayBuffer
from pixel_fans.config import TrainConfig
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, Carry, FNVAEConfig

SEQUENCE_KEYS = ("obs", "action", "reward", "is_first", "change_point", "is_last")
THETA_CHAIN = ("theta_s", "theta_r", "theta_s_prev", "theta_r_prev", "has_theta", "has_prev")
"""The `Carry` fields of the θ chain."""


def model_config(config: TrainConfig) -> FNVAEConfig:
    """The FN-VAE config of a run: D.4's sizes (tiny ones for `debug`) with the ablations."""
    base = FNVAEConfig.tiny() if config.preset == "debug" else FNVAEConfig()
    return replace(
        base,
        latent_dim=config.latent_dim,
        theta_s_dim=config.theta_s_dim,
        theta_r_dim=config.theta_r_dim,
        mixed_theta_encoder=config.mixed_theta,
        learn_masks=not config.no_masks,
        k_sparse=0.0 if config.no_sparsity else config.sparsity_weight,
        k_smooth=0.0 if config.no_smoothness else base.k_smooth,
        smoothness=config.smoothness,
        mask_warmup_steps=config.mask_warmup_updates,
        mask_gradient=config.mask_gradient,
        mask_anneal_steps=max(config.init_updates - config.mask_warmup_updates, 1),
    )


def build_model(config: TrainConfig, spec: EnvSpec, device: torch.device) -> FNVAE:
    return FNVAE(spec, model_config(config)).to(device)


def to_model_batch(sample: Mapping[str, np.ndarray], device: torch.device
                   ) -> dict[str, torch.Tensor]:
    """A replay `sample_sequences` dict as the FN-VAE's batch (`pixel_fans.model.batch`)."""
    batch = {key: torch.as_tensor(np.asarray(sample[key])) for key in SEQUENCE_KEYS}
    for key in ("is_first", "change_point", "is_last"):
        batch[key] = batch[key].bool()
    if batch["obs"].dtype != torch.uint8:
        batch["obs"] = batch["obs"].float()
    batch["action"] = batch["action"].float()
    batch["reward"] = batch["reward"].float()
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


@torch.no_grad()
def relabel_replay(model: FNVAE, replay: ReplayBuffer, device: torch.device,
                   chunk: int = 512) -> None:
    """Overwrite the θ^s, θ^r (and pixel latent states) of every kept slot from the oldest kept
    episode start on with the posterior means `model` infers, filtering the slots in write order
    as one θ chain, `chunk` slots per pass (the carry joins the passes; the sequence pass equals
    acting's step-by-step one). Slots before that start keep what they hold."""
    step = replay.stored("step")
    starts = np.flatnonzero(step == 0)
    begin = int(starts[0]) if starts.size else len(replay)
    keys = ("theta_s", "theta_r", "latent_state") if model.dims.pixels else ("theta_s", "theta_r")
    values = {key: replay.stored(key) for key in keys}
    inputs = {key: replay.stored(key) for key in ("action", "reward", "change_point", "is_last")}
    training = model.training
    model.eval()
    carry = model.initial_carry(1, device)
    for low in range(begin, len(replay), chunk):
        slots = np.arange(low, min(low + chunk, len(replay)))
        sample = {key: value[slots][None] for key, value in inputs.items()}
        sample["obs"] = replay.observation(slots)[None]
        sample["is_first"] = step[slots][None] == 0
        out, carry = model.observe(to_model_batch(sample, device), carry)
        values["theta_s"][slots] = out.factors.theta_s_mean[0].cpu().numpy()
        values["theta_r"][slots] = out.factors.theta_r_mean[0].cpu().numpy()
        if model.dims.pixels:
            values["latent_state"][slots] = out.states.mean[0].cpu().numpy()
    model.train(training)
    for key, array in values.items():
        replay.overwrite(key, array)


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
        _, carry = model.observe({key: value[:, :steps] for key, value in batch.items()})
    model.train(training)
    if chain is not None:
        carry = carry._replace(**{key: getattr(chain, key) for key in THETA_CHAIN})
    return {key: value[:, steps:] for key, value in batch.items()}, carry


class ModelUpdater:
    """Adam on the FN-VAE's parameter groups; skips (and counts) non-finite updates."""

    def __init__(self, model: FNVAE) -> None:
        self.model = model
        self.optimizer = torch.optim.Adam(model.param_groups())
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
        batch, carry = burn_in_carry(self.model, batch, carry, burn_in)
        self.model.train()
        output = self.model.loss(batch, carry)
        total = output.total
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
