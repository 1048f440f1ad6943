"""`FNVAE`: the factored world model of appendix D, for stacked pixels and symbolic states alike.

Pixel mode is the extended FN-VAE of D.3 (Fig. A10): CNN encoder, state inference LSTM, factored
state dynamics as the prior of the latent state, observation decoder with c^{s→o}. Symbolic mode
is the same class with the identity encoder: the state is observed, so state inference and the
image decoder drop out and the observation terms become the state terms of Eq. A3–A4.

Verbs (the paper's vocabulary): `encode`, `infer_factors`, `infer_states`, `transition`,
`decode`, `reward`; `observe` runs a batch of sequences (see `pixel_fans.model.batch`), `step`
one new observation per env for acting. Recurrent state goes in and out as a `Carry`. The
objective is `model/objective.py`'s `fnvae_loss`, which reads the model's outputs.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

from pixel_fans.encoders import ConvEncoder, IdentityEncoder
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model.batch import check_batch, shift_previous, valid_actions
from pixel_fans.model.change_factors import ChangeFactors
from pixel_fans.model.config import FNVAEConfig, resolve_dims
from pixel_fans.model.decoders import (
    ObservationDecoder,
    ObservationPredictor,
    RewardDecoder,
    RewardPredictor,
)
from pixel_fans.model.factored import FactoredDynamics
from pixel_fans.model.graph import LearnedGraph, MaskData
from pixel_fans.model.masks import GraphMasks, MaskedInput
from pixel_fans.model.state_inference import StateInference
from pixel_fans.model.types import (
    Carry,
    FactorOutput,
    SequenceOutput,
    StateOutput,
    StepOutput,
)

Masks = dict[str, torch.Tensor]


class FNVAE(nn.Module):
    """The FN-VAE built from an `EnvSpec` (pixels → `(k, H, W, 3)` frames, else `(d,)` states)."""

    reward_loc: torch.Tensor
    reward_scale: torch.Tensor

    def __init__(self, spec: EnvSpec, config: FNVAEConfig | None = None) -> None:
        super().__init__()
        self.spec = spec
        self.config = cfg = config or FNVAEConfig()
        self.dims = dims = resolve_dims(spec, cfg)
        d, m, p = dims.state_dim, dims.action_dim, dims.theta_s_dim
        self.encoder: ConvEncoder | IdentityEncoder = (
            ConvEncoder(dims.frame_stack, dims.image_size, cfg.cnn_filters, cfg.cnn_kernels)
            if dims.pixels
            else IdentityEncoder(d)
        )
        features = self.encoder.feature_dim
        self.masks = GraphMasks(dims, cfg)
        self.change_factors = ChangeFactors(dims, cfg, features)
        self.state_inference = (
            StateInference(features + m + 1, cfg.inference_hidden, cfg.lstm_hidden, d, p)
            if dims.pixels
            else None
        )
        self.dynamics = FactoredDynamics(d, m, p, cfg.dynamics_hidden)
        self.decoder = ObservationDecoder(dims, cfg)
        self.obs_predictor = ObservationPredictor(dims, cfg)
        self.reward_decoder = RewardDecoder(dims, cfg)
        self.reward_predictor = RewardPredictor(dims, cfg)
        self.register_buffer("reward_loc", torch.zeros(()))
        self.register_buffer("reward_scale", torch.ones(()))

    # --- carries and normalisation -----------------------------------------------------------

    def initial_carry(self, batch_size: int, device: torch.device | str | None = None) -> Carry:
        """Zeros for a fresh process: no θ yet (the first CF prior is N(0, I))."""
        dims, hid = self.dims, self.config.lstm_hidden
        device = device if device is not None else self.reward_loc.device
        z = lambda *shape: torch.zeros(batch_size, *shape, device=device)  # noqa: E731
        no = torch.zeros(batch_size, dtype=torch.bool, device=device)
        state_hid = hid if dims.pixels else 0
        r_hid = 0 if self.config.mixed_theta_encoder else hid
        p, q = dims.theta_s_dim, dims.theta_r_dim
        return Carry(
            z(state_hid), z(state_hid), z(hid), z(hid), z(r_hid), z(r_hid),
            z(p), z(q), z(p), z(q), no, no.clone(), z(dims.state_dim), no.clone(),
            z(dims.action_dim), z(),
        )

    def set_normalization(
        self,
        reward_loc: float,
        reward_scale: float,
        obs_loc: torch.Tensor | None = None,
        obs_scale: torch.Tensor | None = None,
    ) -> None:
        """Fix reward (and symbolic state) normalisation: x → (x − loc) / scale. A constant reward
        (scale < 1e-6, e.g. no success yet in a sparse task) keeps scale 1; others are floored at
        0.01."""
        scale = float(reward_scale)
        self.reward_loc.fill_(float(reward_loc))
        self.reward_scale.fill_(1.0 if not scale >= 1e-6 else max(scale, 1e-2))
        if obs_loc is not None and obs_scale is not None:
            if not isinstance(self.encoder, IdentityEncoder):
                raise ValueError("obs normalisation applies to symbolic states only")
            self.encoder.set_stats(obs_loc.to(self.reward_loc), obs_scale.to(self.reward_loc))

    @torch.no_grad()
    def fit_normalization(self, batch: Mapping[str, torch.Tensor]) -> None:
        """Set the normalisation from a batch's rewards (and states, in symbolic mode); an
        episode's final padded reward is not one."""
        r = batch["reward"].float()[valid_actions(batch)]
        obs = None if self.dims.pixels else batch["obs"].float().flatten(0, -2)
        self.set_normalization(
            r.mean().item(), r.std().item() if r.numel() > 1 else 1.0,
            None if obs is None else obs.mean(0), None if obs is None else obs.std(0),
        )

    def normalize_reward(self, reward: torch.Tensor) -> torch.Tensor:
        return (reward.to(self.reward_loc.dtype) - self.reward_loc) / self.reward_scale

    def denormalize_reward(self, reward: torch.Tensor) -> torch.Tensor:
        return reward * self.reward_scale + self.reward_loc

    # --- the verbs ---------------------------------------------------------------------------

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """obs `(B, T, k, H, W, 3)` uint8 | `(B, T, d)` float → features `(B, T, F)`."""
        return self.encoder(obs)

    def infer_factors(
        self,
        features: torch.Tensor,
        prev_action: torch.Tensor,
        prev_reward: torch.Tensor,
        is_first: torch.Tensor,
        change_point: torch.Tensor,
        carry: Carry,
        sample: bool | None = None,
    ) -> tuple[FactorOutput, Carry]:
        """q_φ^s, q_φ^r over a sequence: features `(B, T, F)`, prev_action `(B, T, m)`,
        prev_reward `(B, T)` normalised, is_first / change_point `(B, T)` bool."""
        sample = self.training if sample is None else sample
        flag = change_point.to(features.dtype).unsqueeze(-1)
        x = torch.cat([features, prev_action, prev_reward.unsqueeze(-1), flag], -1)
        return self.change_factors.infer(x, is_first, change_point, carry, sample)

    def infer_states(
        self,
        features: torch.Tensor,
        prev_action: torch.Tensor,
        prev_reward: torch.Tensor,
        is_first: torch.Tensor,
        theta_s: torch.Tensor,
        carry: Carry,
        sample: bool | None = None,
    ) -> tuple[StateOutput, Carry]:
        """q_φ^o(s_t | τ_{0:t}, θ^s) `(B, T, d)` (symbolic: the normalised state itself)."""
        sample = self.training if sample is None else sample
        if self.state_inference is None:
            zeros = torch.zeros_like(features)
            out = StateOutput(features, zeros, features)
        else:
            x = torch.cat([features, prev_action, prev_reward.unsqueeze(-1)], -1)
            hs, h, c = self.state_inference.history.scan(x, is_first, carry.state_h, carry.state_c)
            carry = carry._replace(state_h=h, state_c=c)
            mean, std = self.state_inference.posterior(hs, theta_s)
            out = StateOutput(mean, std, mean + std * torch.randn_like(std) if sample else mean)
        carry = carry._replace(state=out.sample[:, -1], has_state=torch.ones_like(carry.has_state))
        return out, carry

    def transition(
        self, s_prev: torch.Tensor, a_prev: torch.Tensor, theta_s: torch.Tensor,
        masks: Masks | None = None, valid: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """p_γ^o(s_t | s_{t-1}, a_{t-1}, θ^s; C^{s→s}, C^{a→s}, C^{θs→s}) → mean, std `(..., d)`;
        valid `(...)` bool: rows with a real s_{t-1} (None: all)."""
        masks = self.masks.sample() if masks is None else masks
        return self.dynamics(s_prev, a_prev, theta_s, masks, valid)

    def decode(self, states: torch.Tensor, masks: Masks | None = None) -> torch.Tensor:
        """p_α1(o | c^{s→o} ⊙ s): frames `(..., k, H, W, 3)` in [-0.5, 0.5] or states `(..., d)`."""
        return self.decoder(states, self.masks.sample() if masks is None else masks)

    def predict_next_state(
        self, states: torch.Tensor, actions: torch.Tensor, theta_s: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """p_α2: mean, std of s_{t+1} from (s_t, a_t, θ^s_t), `(..., d)`."""
        return self.obs_predictor(states, actions, theta_s)

    def predict_observation(
        self, states: torch.Tensor, actions: torch.Tensor, theta_s: torch.Tensor
    ) -> torch.Tensor:
        """p_α2(o_{t+1} | s_t, a_t, θ^s): the predicted next observation (decoded)."""
        return self.decode(self.predict_next_state(states, actions, theta_s)[0])

    def reward(
        self, states: torch.Tensor, actions: torch.Tensor, theta_r: torch.Tensor,
        masks: Masks | None = None, valid: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """p_β1: mean, std of r_t (normalised units) from (c^{s→r} ⊙ s_t, c^{a→r} ⊙ a_t, θ^r_t);
        valid `(...)` bool: rows with a real action (None: all)."""
        return self.reward_decoder(states, actions, theta_r,
                                   self.masks.sample() if masks is None else masks, valid)

    def predict_reward(
        self, states: torch.Tensor, actions: torch.Tensor, next_actions: torch.Tensor,
        theta_r: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """p_β2: mean, std of r_{t+1} (normalised units) from (s_t, a_t, a_{t+1}, θ^r_t)."""
        return self.reward_predictor(states, actions, next_actions, theta_r)

    # --- sequences, losses, acting -------------------------------------------------------------

    def _infer(
        self, obs: torch.Tensor, prev_action: torch.Tensor, prev_reward: torch.Tensor,
        is_first: torch.Tensor, change_point: torch.Tensor, carry: Carry, sample: bool,
        masks: Masks,
    ) -> tuple[SequenceOutput, Carry]:
        features = self.encode(obs)
        carry_has_state = carry.has_state
        factors, carry = self.infer_factors(features, prev_action, prev_reward, is_first,
                                            change_point, carry, sample)
        # The filtered θ^s, not the segment-held one: the held value is the posterior at the
        # segment's end, which acting cannot know yet.
        states, carry_out = self.infer_states(features, prev_action, prev_reward, is_first,
                                              factors.theta_s_filtered, carry, sample)
        prev_state = shift_previous(states.sample, is_first, carry.state)
        has_prev = torch.ones_like(is_first)
        has_prev[:, 0] = carry_has_state
        has_prev &= ~is_first
        out = SequenceOutput(features, factors, states, masks, prev_action, prev_state, has_prev)
        return out, carry_out

    def observe(
        self, batch: Mapping[str, torch.Tensor], carry: Carry | None = None
    ) -> tuple[SequenceOutput, Carry]:
        """Infer θ and s over a batch of sequences (layout: `pixel_fans.model.batch`)."""
        b, _ = check_batch(batch, self.dims)
        carry = self.initial_carry(b, batch["action"].device) if carry is None else carry
        is_first = batch["is_first"]
        action = batch["action"].to(self.reward_loc.dtype)
        reward = self.normalize_reward(batch["reward"])
        prev_action = shift_previous(action, is_first, carry.action)
        prev_reward = shift_previous(reward, is_first, self.normalize_reward(carry.reward))
        out, carry = self._infer(batch["obs"], prev_action, prev_reward, is_first,
                                 batch["change_point"], carry, self.training,
                                 self.masks.sample(tuple(is_first.shape)))
        return out, carry._replace(action=action[:, -1], reward=batch["reward"][:, -1].float())

    @torch.no_grad()
    def step(
        self, obs: torch.Tensor, prev_action: torch.Tensor, prev_reward: torch.Tensor,
        is_first: torch.Tensor, change_point: torch.Tensor, carry: Carry,
    ) -> tuple[StepOutput, Carry]:
        """One new observation per env, for acting: obs `(B, *obs_shape)`, the action and raw
        reward that led to it `(B, m)`, `(B,)` (ignored where is_first), is_first / change_point
        `(B,)` bool. Uses posterior means and binary masks; returns s_t, θ means, the new carry."""
        keep = (~is_first).to(self.reward_loc.dtype)
        prev_action = prev_action.to(self.reward_loc) * keep[:, None]
        raw_reward = prev_reward.to(self.reward_loc) * keep
        prev_reward = self.normalize_reward(raw_reward) * keep
        masks = {key: self.masks.binary(key) for key in self.masks.specs}
        out, carry = self._infer(obs.unsqueeze(1), prev_action[:, None], prev_reward[:, None],
                                 is_first[:, None], change_point[:, None], carry, False, masks)
        result = StepOutput(
            state=out.states.mean[:, 0],
            theta_s=out.factors.theta_s_mean[:, 0],
            theta_r=out.factors.theta_r_mean[:, 0],
        )
        return result, carry._replace(action=prev_action, reward=raw_reward)

    # --- the graph -----------------------------------------------------------------------------

    def anneal(self, step: int) -> float:
        """Set the mask warm-up and temperature for update `step` (see `masks.py`); returns τ."""
        return self.masks.anneal(step)

    def freeze_graph(self) -> None:
        """Fix the masks (Alg. A2 after model initialisation: updateG = False)."""
        self.masks.freeze()
        for module in self.modules():
            if isinstance(module, MaskedInput):
                module.freeze()

    def graph(self) -> LearnedGraph:
        """The learned graph (binary values and probabilities, named rows and columns)."""
        data = {}
        for key, spec in self.masks.specs.items():
            data[spec.name] = MaskData(
                spec.rows, spec.cols,
                self.masks.binary(key).detach().cpu().numpy().astype(int),
                self.masks.probs(key).detach().cpu().numpy(),
            )
        return LearnedGraph(data)

    def param_groups(self) -> list[dict[str, object]]:
        """Adam groups: networks at `learning_rate`, mask logits at `mask_learning_rate`."""
        masks = {id(p) for p in self.masks.parameters()}
        nets = [p for p in self.parameters() if id(p) not in masks and p.requires_grad]
        frozen = bool(self.masks.frozen) or not self.config.learn_masks
        logits = [] if frozen else list(self.masks.parameters())
        groups: list[dict[str, object]] = [{"params": nets, "lr": self.config.learning_rate}]
        if logits:
            groups.append({"params": logits, "lr": self.config.mask_learning_rate})
        return groups

    def __repr__(self) -> str:
        dims = self.dims
        mode = "pixels" if dims.pixels else "symbolic"
        total = sum(p.numel() for p in self.parameters())
        lines = [
            f"FNVAE({mode} {dims.obs_shape}, d={dims.state_dim}, m={dims.action_dim}, "
            f"θ^s={dims.theta_s_dim}, θ^r={dims.theta_r_dim}, params={total:,})"
        ]
        for name, module in self.named_children():
            count = sum(p.numel() for p in module.parameters())
            lines.append(f"  {name:<18} {type(module).__name__:<22} {count:>12,}")
        return "\n".join(lines)
