"""Building the FN-VAE for a run and updating it (Alg. A1), with non-finite updates skipped."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import torch

from pixel_fans.config import TrainConfig
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, FNVAEConfig

SEQUENCE_KEYS = ("obs", "action", "reward", "is_first", "change_point")


def model_config(config: TrainConfig) -> FNVAEConfig:
    """The FN-VAE config of a run: D.4's sizes (tiny ones for `debug`) with the ablations."""
    base = FNVAEConfig.tiny() if config.preset == "debug" else FNVAEConfig()
    return replace(
        base,
        latent_dim=config.latent_dim,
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
    batch["is_first"] = batch["is_first"].bool()
    batch["change_point"] = batch["change_point"].bool()
    if batch["obs"].dtype != torch.uint8:
        batch["obs"] = batch["obs"].float()
    batch["action"] = batch["action"].float()
    batch["reward"] = batch["reward"].float()
    return {key: value.to(device) for key, value in batch.items()}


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

    def update(self, batch: Mapping[str, torch.Tensor]) -> dict[str, float]:
        """One gradient step; returns `loss/<term>` values (or `model/skipped` when skipped)."""
        self.model.train()
        output = self.model.loss(batch)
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
