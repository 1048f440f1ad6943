"""Values that go in and out of the FN-VAE: the recurrent carry and the outputs of its verbs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

from pixel_fans.model.segments import FactorTrack


class Carry(NamedTuple):
    """Everything the model remembers between calls, per batch element (DreamerV3 style).

    Episode starts (`is_first`) zero the history LSTMs, the last state, action and reward; the θ
    chain (`theta_*`, `theta_*_prev`) runs on across episodes, because across-episode change is a
    process over episodes. Build one with `FNVAE.initial_carry`.
    """

    state_h: torch.Tensor
    """`(B, H)` state-inference LSTM hidden state (`(B, 0)` in symbolic mode)."""
    state_c: torch.Tensor
    """`(B, H)` state-inference LSTM cell state."""
    cf_s_h: torch.Tensor
    """`(B, H)` θ^s inference LSTM hidden (the joint one with `mixed_theta_encoder`)."""
    cf_s_c: torch.Tensor
    """`(B, H)` θ^s inference LSTM cell."""
    cf_r_h: torch.Tensor
    """`(B, H)` θ^r inference LSTM hidden (`(B, 0)` with `mixed_theta_encoder`)."""
    cf_r_c: torch.Tensor
    """`(B, H)` θ^r inference LSTM cell."""
    theta_s: torch.Tensor
    """`(B, p)` latest θ^s of the current segment."""
    theta_r: torch.Tensor
    """`(B, q)` latest θ^r of the current segment."""
    theta_s_prev: torch.Tensor
    """`(B, p)` θ^s of the previous segment (θ_{m-1})."""
    theta_r_prev: torch.Tensor
    """`(B, q)` θ^r of the previous segment."""
    has_theta: torch.Tensor
    """`(B,)` bool: `theta_*` hold a value."""
    has_prev: torch.Tensor
    """`(B,)` bool: `theta_*_prev` hold a value (else the CF prior is N(0, I))."""
    state: torch.Tensor
    """`(B, d)` last inferred state s_{t-1}."""
    has_state: torch.Tensor
    """`(B,)` bool: `state` holds a value of the current episode."""
    action: torch.Tensor
    """`(B, m)` last action a_{t-1} (the next step's LSTM input)."""
    reward: torch.Tensor
    """`(B,)` last reward r_{t-1}, raw units."""

    def detach(self) -> Carry:
        """The same carry cut from the autograd graph (truncated back-propagation)."""
        return Carry(*(x.detach() for x in self))


@dataclass
class FactorOutput:
    """`FNVAE.infer_factors`: θ^s and θ^r over a sequence."""

    theta_s: torch.Tensor
    """`(B, T, p)` θ^s each step decodes with (held per segment by `theta_posterior="segment"`)."""
    theta_r: torch.Tensor
    """`(B, T, q)` θ^r each step decodes with."""
    theta_s_mean: torch.Tensor
    """`(B, T, p)` filtered posterior mean of θ^s at each step (history up to t only)."""
    theta_r_mean: torch.Tensor
    """`(B, T, q)` filtered posterior mean of θ^r."""
    theta_s_filtered: torch.Tensor
    """`(B, T, p)` θ^s drawn from each step's filtered posterior (its mean in eval mode): what
    the state posterior is conditioned on, in training as when acting (history up to t only)."""
    tracks: dict[str, FactorTrack]
    """Per inference group (`s`, `r`, or `sr` when mixed): the filtered posterior in full."""
    kl_rows: torch.Tensor
    """`(B, T)` bool: steps whose posterior pays the KL (segment ends, or every step)."""
    end_index: torch.Tensor
    """`(B, T)` long: last step of each step's segment."""


@dataclass
class StateOutput:
    """`FNVAE.infer_states`: q(s_t | τ_{0:t}, θ^s) over a sequence (all `(B, T, d)`)."""

    mean: torch.Tensor
    """Posterior mean (symbolic: the normalised observed state)."""
    std: torch.Tensor
    """Posterior std (symbolic: zeros)."""
    sample: torch.Tensor
    """s_t used by the decoders (the mean in eval mode and in symbolic mode)."""


@dataclass
class SequenceOutput:
    """`FNVAE.observe`: everything inferred from one batch of sequences."""

    features: torch.Tensor
    """`(B, T, F)` encoder features."""
    factors: FactorOutput
    states: StateOutput
    masks: dict[str, torch.Tensor]
    """The masks used in this pass, by key (`s_to_s`, ...)."""
    prev_action: torch.Tensor
    """`(B, T, m)` a_{t-1} (zeros at episode starts)."""
    prev_state: torch.Tensor
    """`(B, T, d)` s_{t-1} (zeros at episode starts)."""
    has_prev_state: torch.Tensor
    """`(B, T)` bool: a transition s_{t-1} → s_t exists."""


@dataclass
class StepOutput:
    """`FNVAE.step`: what the policy needs after one observation, all means."""

    state: torch.Tensor
    """`(B, d)` s_t: posterior mean (pixels) or the normalised state (symbolic)."""
    theta_s: torch.Tensor
    """`(B, p)` filtered posterior mean of θ^s given the history up to this step."""
    theta_r: torch.Tensor
    """`(B, q)` filtered posterior mean of θ^r."""


@dataclass
class LossOutput:
    """`FNVAE.loss`: the weighted total, every term by name, and what was inferred."""

    total: torch.Tensor
    """Scalar to minimise: k1·rec + k2·pred + k3·KL + k4·sparse + k5·smooth."""
    terms: dict[str, torch.Tensor]
    """Unweighted scalar terms by name (see `objective.py`)."""
    output: SequenceOutput
    carry: Carry
    """The carry after the last step (for the next chunk of the same sequences)."""
