"""Perception while acting: the FN-VAE's filtered estimates for each new observation.

The recurrent carry is explicit and lives here, one per env; `observe` feeds the newest
observation with the action and reward that led to it (ignored at episode starts) and returns
what the policy reads. The θ chain in the carry runs on across episodes (across-episode change is a
process over episodes), so the carry is part of the checkpoint.

θ for the policy: the filtered posterior mean given the history up to the current step. Alg. A2
draws θ at a change point from the CF dynamics prior p_γ(θ_m | θ_{m−1}) and holds it; the
posterior adds the evidence of the new segment seen so far to that prior and equals it before any
such evidence exists, so it is the better-informed of the two (docs/paper_map.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, Carry


@dataclass(frozen=True)
class Percept:
    """What the agent knows after one observation (1-D arrays)."""

    state: np.ndarray
    """The observed state (symbolic) or the latent state's posterior mean (pixels)."""
    theta_s: np.ndarray | None
    """Inferred θ^s (None without a model)."""
    theta_r: np.ndarray | None
    """Inferred θ^r (None without a model)."""


def change_point(spec: EnvSpec, is_first: bool, global_step: int) -> bool:
    """Whether the observation reached at `global_step` starts a new θ segment.

    Row t of a model batch holds o_t, whose transition from o_{t−1} ran under the env's factor of
    step `global_step − 1`; that factor is new when the env changed it there.
    """
    if is_first or spec.change_kind == "continuous":
        return True
    if spec.change_kind == "within_episode":
        return (global_step - 1) % spec.change_interval == 0
    return False


class Perception:
    """Runs `FNVAE.step` over one env's observations, or passes states through without a model."""

    def __init__(self, model: FNVAE | None, spec: EnvSpec, device: torch.device) -> None:
        self.model, self.spec, self.device = model, spec, device
        self.carry: Carry | None = model.initial_carry(1, device) if model is not None else None

    def reset(self) -> None:
        """Forget everything, the θ chain too (a fresh process, e.g. an evaluation)."""
        if self.model is not None:
            self.carry = self.model.initial_carry(1, self.device)

    def observe(self, obs: np.ndarray, prev_action: np.ndarray, prev_reward: float,
                is_first: bool, change: bool) -> Percept:
        if self.model is None:
            return Percept(np.asarray(obs, np.float32), None, None)
        assert self.carry is not None
        as_batch = torch.as_tensor(np.asarray(obs)[None], device=self.device)
        if as_batch.dtype != torch.uint8:
            as_batch = as_batch.float()
        out, self.carry = self.model.step(
            as_batch,
            torch.as_tensor(np.asarray(prev_action, np.float32)[None], device=self.device),
            torch.tensor([float(prev_reward)], device=self.device),
            torch.tensor([is_first], device=self.device),
            torch.tensor([change], device=self.device),
            self.carry,
        )
        state = (out.state[0].cpu().numpy() if self.spec.pixels
                 else np.asarray(obs, np.float32))
        return Percept(state, out.theta_s[0].cpu().numpy(), out.theta_r[0].cpu().numpy())

    def state_dict(self) -> dict[str, object]:
        return {"carry": None if self.carry is None else [x.cpu() for x in self.carry]}

    def load_state_dict(self, state: Mapping[str, object]) -> None:
        saved = state["carry"]
        if saved is not None:
            assert isinstance(saved, list | tuple)
            self.carry = Carry(*(torch.as_tensor(x).to(self.device) for x in saved))
