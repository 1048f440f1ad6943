"""Relabelling a replay with what the current FN-VAE infers: θ^s, θ^r (and pixel latent states).

The replay's θ are what acting inferred with the model of its time; `relabel_replay` replaces them
with what the current model infers, in one filtering pass in write order, as acting would have.
"""

from __future__ import annotations

import numpy as np
import torch

from pixel_fans.agent.replay import ReplayBuffer
from pixel_fans.model import FNVAE
from pixel_fans.model.training import to_model_batch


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
