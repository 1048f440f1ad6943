"""The FN-VAE objective, Eq. A3–A13, every term by name: `fnvae_loss(model, batch, carry)`.

Terms are negative log-likelihoods and KLs to *minimise* (the appendix writes L_vae as an objective
with log-likelihoods and subtracted KL, sparsity and smoothness; Alg. A1 then descends its
gradient, so the signs are flipped here once, consistently):

    total = k1 (rec_obs | rec_dyn  + rec_rw [+ mates]) + k2 (pred_obs | pred_dyn + pred_rw)
          + k3' kl_theta_s + k3 (kl_theta_r [+ kl_s]) + k4 sparse + k5 smooth

Pixel mode (Eq. A9–A13): `rec_obs` −log p_α1(o_t | s_t; c^{s→o}), `pred_obs` −log p_α2(o_{t+1} |
s_t, a_t, θ^s), `kl_s` KL(q_φ^o(s_t | τ, θ^s) ‖ p_γ^o(s_t | s_{t-1}, a_{t-1}, θ^s; C)).
Symbolic mode (Eq. A3–A7): the observation terms are the state terms, `rec_dyn` −log p(s_t |
s_{t-1}, a_{t-1}, θ^s; C) and `pred_dyn` −log p_α2(s_{t+1} | s_t, a_t, θ^s); there is no `kl_s`.
Both: `rec_rw` −log p_β1(r_t | s_t, a_t, θ^r; c), `pred_rw` −log p_β2(r_{t+1} | s_t, a_t, a_{t+1},
θ^r), `kl_theta_s`, `kl_theta_r` (Eq. A5/A11), `sparse` (Eq. A6/A12), `smooth` (Eq. A7/A13, or
the MA / EMA variants of C.5); k3' is `k_kl_theta_s` (k3 during the mask warm-up), k3
`k_kl`, and once the graph is fixed both are `k_kl_policy`. For the masks that learn by the
contrast gradient (by default c^{s→r} and c^{a→r}, `FNVAEConfig.reward_mask_gradient`),
`mask_contrast` (value 0) carries their gradient from the rec and KL terms that read them
(`GraphMasks.contrast_surrogate`; with `paired_contrast`, from the reward head scored with each
edge forced on and off: `paired_reward_gaps`), already weighted.

Scales: likelihood terms sum over the dimensions of one step (pixels: k·H·W·3 values) and average
over the steps they apply to (the reward terms skip an episode's final row, whose action and
reward are padding: `batch.valid_actions`); θ KLs sum over dimensions and over the steps that pay
them, divided by B·T (a per-step rate, so a segment pays once); `smooth` averages over the
B·(T-1) step pairs; `sparse` is the plain weighted L1 over mask probabilities, once per update.

Segment mates (`FNVAEConfig.segment_mates`, not in the appendix): `rec_dyn_mates` and
`rec_rw_mates` score the transitions and rewards of K steps drawn from the change segments of
each sequence's steps under those segments' held θ^s, θ^r, weighted as the rec terms.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from pixel_fans.encoders.cnn import channels_to_frames, frames_to_float
from pixel_fans.model.batch import valid_actions
from pixel_fans.model.fnvae import FNVAE
from pixel_fans.model.losses import (
    gaussian_kl,
    gaussian_nll,
    gaussian_nll_sum,
    kl_rate,
    masked_mean,
    smoothness,
)
from pixel_fans.model.masks import REWARD_MASKS
from pixel_fans.model.types import Carry, LossOutput, SequenceOutput

DYNAMICS_MASKS = ("s_to_s", "a_to_s", "theta_s_to_s")


def fnvae_loss(model: FNVAE, batch: Mapping[str, torch.Tensor],
               carry: Carry | None = None) -> LossOutput:
    """All terms of Eq. A3–A13 on a batch, their weighted total, and the carry after it."""
    out, carry = model.observe(batch, carry)
    terms = compute_terms(model, dict(batch), out)
    return LossOutput(weighted_total(terms, model), terms, out, carry)


def compute_terms(
    model: FNVAE, batch: dict[str, torch.Tensor], out: SequenceOutput
) -> dict[str, torch.Tensor]:
    """Every unweighted loss term of one batch, by name (see the module docstring)."""
    cfg, dims = model.config, model.dims
    is_first = batch["is_first"]
    action = batch["action"].to(out.features.dtype)
    reward = model.normalize_reward(batch["reward"])
    states, factors, masks = out.states, out.factors, out.masks
    s, theta_s, theta_r = states.sample, factors.theta_s, factors.theta_r
    has_next = torch.zeros_like(is_first)
    has_next[:, :-1] = ~is_first[:, 1:]
    acted = valid_actions(batch)  # an episode's final row holds padding, not an action
    terms: dict[str, torch.Tensor] = {}
    surrogates: list[torch.Tensor] = []
    steps = float(is_first.numel())

    def judge(keys: tuple[str, ...], loss: torch.Tensor, valid: torch.Tensor, weight: float,
              averaged_over_valid: bool = True) -> None:
        """The contrast gradient of those of `keys` that learn by it, from a per-child,
        per-step loss `(B, T, rows)`."""
        keys = gap_learned(model, keys, "contrast")
        if keys:
            share = 1.0 if averaged_over_valid else valid.sum().item() / steps
            surrogates.extend(model.masks.contrast_surrogate(key, loss, masks[key], valid,
                                                             weight * share) for key in keys)

    prior_mean, prior_std = model.transition(out.prev_state, out.prev_action, theta_s, masks,
                                             out.has_prev_state)
    next_mean, next_std = model.predict_next_state(s[:, :-1], action[:, :-1], theta_s[:, :-1])
    if dims.pixels:
        # In the decoder's memory layout, so the elementwise terms run over contiguous memory.
        target = channels_to_frames(frames_to_float(batch["obs"]), dims.frame_stack).to(s.dtype)
        recon = model.decode(s, masks)
        rec_obs = gaussian_nll_sum(target, recon, cfg.pixel_std, 2)
        judge(("s_to_o",), rec_obs.unsqueeze(-1), torch.ones_like(is_first), cfg.k_rec)
        terms["rec_obs"] = rec_obs.mean()
        # Alg. A1 moves the masks G only by rec, KL and sparse terms: prediction sees them fixed.
        s_to_o = masks["s_to_o"].detach()
        s_to_o = s_to_o[:, :-1] if s_to_o.dim() == 4 else s_to_o  # per-step masks: steps 0..T-2
        predicted = model.decode(next_mean, {**masks, "s_to_o": s_to_o})
        nll = gaussian_nll_sum(target[:, 1:], predicted, cfg.pixel_std, 2)
        terms["pred_obs"] = masked_mean(nll, has_next[:, :-1])
        has = out.has_prev_state.unsqueeze(-1)
        prior_mean = torch.where(has, prior_mean, torch.zeros_like(prior_mean))
        prior_std = torch.where(has, prior_std, torch.ones_like(prior_std))
        kl_s_dims = gaussian_kl(states.mean, states.std, prior_mean, prior_std)
        judge(DYNAMICS_MASKS, kl_s_dims, out.has_prev_state, cfg.k_kl, averaged_over_valid=False)
        kl_s = kl_s_dims.sum(-1)
        terms["kl_s"] = kl_s.clamp_min(cfg.kl_free_nats).mean() if cfg.kl_free_nats else kl_s.mean()
    else:
        nll_dims = gaussian_nll(s, prior_mean, prior_std)
        judge(DYNAMICS_MASKS, nll_dims, out.has_prev_state, cfg.k_rec)
        terms["rec_dyn"] = masked_mean(nll_dims.sum(-1), out.has_prev_state)
        nll = gaussian_nll(s[:, 1:], next_mean, next_std).sum(-1)
        terms["pred_dyn"] = masked_mean(nll, has_next[:, :-1])

    reward_mean, reward_std = model.reward(s, action, theta_r, masks, acted)
    rec_rw = gaussian_nll(reward, reward_mean, reward_std)
    judge(REWARD_MASKS, rec_rw.unsqueeze(-1), acted, cfg.k_rec)
    paired = gap_learned(model, REWARD_MASKS, "paired_contrast")
    for key, gap in paired_reward_gaps(model, paired, s, action, theta_r, masks, reward, acted,
                                       rec_rw).items():
        surrogates.append(model.masks.gap_surrogate(key, gap, cfg.k_rec))
    terms["rec_rw"] = masked_mean(rec_rw, acted)
    next_mean, next_std = model.predict_reward(
        s[:, :-1], action[:, :-1], action[:, 1:], theta_r[:, :-1]
    )
    nll = gaussian_nll(reward[:, 1:], next_mean, next_std)
    terms["pred_rw"] = masked_mean(nll, has_next[:, :-1] & acted[:, 1:])

    if "mate_obs" in batch:
        terms.update(mate_terms(model, batch, theta_s, theta_r))

    parts = model.change_factors.kl_parts(factors, masks)
    for name, (mean_q, std_q, mean_p, std_p) in parts.items():
        kl_dims = gaussian_kl(mean_q, std_q, mean_p, std_p)
        judge((f"{name}_to_{name}",), kl_dims, factors.kl_rows, kl_weight(model, name),
              averaged_over_valid=False)
        terms[f"kl_{name}"] = kl_rate(kl_dims.sum(-1), factors.kl_rows, cfg.kl_free_nats)

    terms["sparse"] = model.masks.sparsity()
    terms["smooth"] = smoothness(
        theta_s, cfg.smoothness, cfg.smooth_window, cfg.smooth_beta
    ) + smoothness(theta_r, cfg.smoothness, cfg.smooth_window, cfg.smooth_beta)
    if surrogates:
        terms["mask_contrast"] = torch.stack(surrogates).sum()
    return terms


def gap_learned(model: FNVAE, keys: tuple[str, ...], gradient: str) -> tuple[str, ...]:
    """Those of `keys` whose logits learn by a loss gap in this pass, by `gradient`."""
    return tuple(key for key in keys
                 if model.masks.contrasting(key) and model.masks.gradient[key] == gradient)


def paired_reward_gaps(
    model: FNVAE, keys: tuple[str, ...], states: torch.Tensor, actions: torch.Tensor,
    theta_r: torch.Tensor, masks: Mapping[str, torch.Tensor], reward: torch.Tensor,
    acted: torch.Tensor, drawn_nll: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """Per reward mask in `keys`, the gap `(1, cols)` of each edge: the mean reward NLL over the
    acted steps with the edge forced on minus with it forced off, every other edge as drawn
    (`reward_mask_gradient = "paired_contrast"`). Both sides score the same steps and draws, so
    the gap carries the edge's effect without the spread of the loss across the batch. One side
    of each step is the drawn graph, whose NLL `drawn_nll` the loss has; one pass per edge scores
    the graph with that edge flipped.

    states `(B, T, d)`, actions `(B, T, m)`, theta_r `(B, T, q)`, masks the per-step draws
    `(B, T, 1, cols)`, reward `(B, T)` normalised, acted `(B, T)` bool, drawn_nll `(B, T)`."""
    gaps: dict[str, torch.Tensor] = {}
    with torch.no_grad():
        for key in keys:
            draws = masks[key]
            cols = draws.shape[-1]
            edge = torch.eye(cols, dtype=draws.dtype, device=draws.device)[:, None, None, None]
            flipped = draws + edge * (1.0 - 2.0 * draws)  # (cols, B, T, 1, cols): edge j flipped
            s, a, tr, valid, r = (x.expand(cols, *x.shape)
                                  for x in (states, actions, theta_r, acted, reward))
            mean, std = model.reward_decoder(s, a, tr, {**masks, key: flipped}, valid, track=False)
            flipped_nll = gaussian_nll(r, mean, std)  # (cols, B, T)
            sign = 2.0 * draws[..., 0, :].movedim(-1, 0) - 1.0  # +1 where the edge was drawn
            gap = sign * (drawn_nll.detach() - flipped_nll) * acted
            gaps[key] = (gap.sum((1, 2)) / acted.sum().clamp_min(1)).unsqueeze(0)
    return gaps


def mate_terms(model: FNVAE, batch: dict[str, torch.Tensor], theta_s: torch.Tensor,
               theta_r: torch.Tensor) -> dict[str, torch.Tensor]:
    """`rec_dyn_mates`, `rec_rw_mates`: the held θ^s, θ^r `(B, T, p)`, `(B, T, q)` of each mate's
    anchor step decoding the mate's transition and reward (`FNVAEConfig.segment_mates`)."""
    anchor = batch["mate_anchor"].unsqueeze(-1)
    theta_s = theta_s.gather(1, anchor.expand(-1, -1, theta_s.shape[-1]))
    theta_r = theta_r.gather(1, anchor.expand(-1, -1, theta_r.shape[-1]))
    obs, prev_obs = model.encode(batch["mate_obs"]), model.encode(batch["mate_prev_obs"])
    b, k = obs.shape[:2]
    masks = model.masks.sample((b, k))
    has_prev, acted = batch["mate_has_prev"], batch["mate_acted"]
    mean, std = model.transition(prev_obs, batch["mate_prev_action"], theta_s, masks, has_prev)
    reward_mean, reward_std = model.reward(obs, batch["mate_action"], theta_r, masks, acted)
    reward = model.normalize_reward(batch["mate_reward"])
    return {"rec_dyn_mates": masked_mean(gaussian_nll(obs, mean, std).sum(-1), has_prev),
            "rec_rw_mates": masked_mean(gaussian_nll(reward, reward_mean, reward_std), acted)}


def weighted_total(terms: dict[str, torch.Tensor], model: FNVAE) -> torch.Tensor:
    """k1·rec + k2·pred + k3·KL + k4·sparse + k5·smooth over the terms present (each KL at
    its `kl_weight`)."""
    cfg = model.config
    groups = {
        "rec": cfg.k_rec, "pred": cfg.k_pred,
        "sparse": cfg.k_sparse, "smooth": cfg.k_smooth, "mask": 1.0,  # weighted inside
    }
    total = next(iter(terms.values())).new_zeros(())
    for name, value in terms.items():
        group, _, variable = name.partition("_")
        weight = kl_weight(model, variable) if group == "kl" else groups[group]
        total = total + weight * value
    return total


def kl_weight(model: FNVAE, name: str) -> float:
    """k3 of the KL of variable `name` (`theta_s`, `theta_r`, `s`): `k_kl_policy` for all once
    the graph is fixed; before, `k_kl_theta_s` for θ^s once the mask warm-up is over (during it
    θ^s learns at `k_kl`, as θ^r does), else `k_kl`."""
    cfg = model.config
    if bool(model.masks.frozen):
        return cfg.k_kl_policy
    if name == "theta_s" and not bool(model.masks.warming_up):
        return cfg.k_kl_theta_s
    return cfg.k_kl
