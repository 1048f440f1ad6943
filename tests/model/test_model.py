"""The FN-VAE: loss terms and their gradients, both modes through one class, carries, segments."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import pytest
import torch
from fnvae_helpers import make_batch, make_model, make_spec

from pixel_fans.model import FNVAE, FNVAEConfig
from pixel_fans.model.config import PAPER_VALUES
from pixel_fans.model.losses import smoothness
from pixel_fans.model.objective import fnvae_loss, weighted_total

# Each term must reach these parameter prefixes (its own networks and masks).
OWNERS = {
    "rec_obs": ["encoder.", "state_inference.", "decoder.", "masks.logits.s_to_o"],
    "pred_obs": ["obs_predictor.", "decoder."],
    "kl_s": ["dynamics.", "state_inference.", "masks.logits.s_to_s", "masks.logits.a_to_s",
             "masks.logits.theta_s_to_s"],
    "rec_dyn": ["dynamics.", "masks.logits.s_to_s", "masks.logits.a_to_s",
                "masks.logits.theta_s_to_s", "change_factors.inference.s."],
    "pred_dyn": ["obs_predictor.", "change_factors.inference.s."],
    "rec_rw": ["reward_decoder.", "change_factors.inference.r."],
    # the reward masks learn by contrast (`reward_mask_gradient`): the rec_rw gap, w/ and w/o
    "mask_contrast": ["masks.logits.s_to_r", "masks.logits.a_to_r"],
    "pred_rw": ["reward_predictor.", "change_factors.inference.r."],
    "kl_theta_s": ["change_factors.inference.s.", "change_factors.dynamics_s.",
                   "masks.logits.theta_s_to_theta_s"],
    "kl_theta_r": ["change_factors.inference.r.", "change_factors.dynamics_r.",
                   "masks.logits.theta_r_to_theta_r"],
    "sparse": ["masks.logits."],
    "smooth": ["change_factors.inference.s.", "change_factors.inference.r."],
}
# ...and must not reach these (a term that moved them would break Alg. A1's split of updates).
NOT_OWNERS = {
    "pred_obs": ["masks."], "pred_dyn": ["masks.", "dynamics."], "pred_rw": ["masks."],
    "rec_rw": ["dynamics.", "obs_predictor.", "masks."], "sparse": ["dynamics.", "decoder."],
    "mask_contrast": ["masks.logits.s_to_s", "reward_decoder.", "dynamics."],
    "kl_theta_s": ["reward_decoder."], "kl_theta_r": ["dynamics."],
}
PIXEL_TERMS = {"rec_obs", "pred_obs", "kl_s", "rec_rw", "pred_rw", "kl_theta_s", "kl_theta_r",
               "sparse", "smooth", "mask_contrast"}
SYMBOLIC_TERMS = {"rec_dyn", "pred_dyn", "rec_rw", "pred_rw", "kl_theta_s", "kl_theta_r",
                  "sparse", "smooth", "mask_contrast"}


def _grad_norms(model: FNVAE, prefix: str) -> float:
    norms = [p.grad.abs().sum().item() for name, p in model.named_parameters()
             if name.startswith(prefix) and p.grad is not None]
    return sum(norms)


@pytest.mark.parametrize("pixels", [False, True])
def test_every_term_is_finite_and_reaches_its_own_parameters(pixels: bool) -> None:
    # edges at σ 0.5: a contrast mask learns only where its draws differ within the batch
    model = make_model(pixels, mask_init_logit=0.0)
    batch = make_batch(pixels)
    names = set(fnvae_loss(model, batch).terms)
    assert names == (PIXEL_TERMS if pixels else SYMBOLIC_TERMS)
    for name in names:
        model.zero_grad(set_to_none=True)
        term = fnvae_loss(model, batch).terms[name]
        assert torch.isfinite(term), f"{name} = {term}"
        term.backward()
        for prefix in OWNERS[name]:
            assert any(n.startswith(prefix) for n, _ in model.named_parameters()), prefix
            assert _grad_norms(model, prefix) > 0, f"{name} sends no gradient to {prefix}"
        for prefix in NOT_OWNERS.get(name, []):
            assert _grad_norms(model, prefix) == 0, f"{name} leaks gradient into {prefix}"


@pytest.mark.parametrize("pixels", [False, True])
def test_total_is_the_d4_weighted_sum(pixels: bool) -> None:
    model = make_model(pixels, **PAPER_VALUES)  # D.4's k3, k4 (the defaults' are the recipe's)
    out = fnvae_loss(model, make_batch(pixels))
    t = out.terms
    obs = ("rec_obs", "pred_obs") if pixels else ("rec_dyn", "pred_dyn")
    kl = t["kl_theta_s"] + t["kl_theta_r"] + (t["kl_s"] if pixels else 0.0)
    expected = (0.8 * (t[obs[0]] + t["rec_rw"]) + 0.8 * (t[obs[1]] + t["pred_rw"]) + 0.5 * kl
                + 0.1 * t["sparse"] + 0.02 * t["smooth"])
    assert torch.allclose(out.total, expected)


def test_sparsity_is_the_weighted_l1_of_the_edge_probabilities() -> None:
    model = make_model(pixels=True)
    d, m, p, q = 6, 2, 4, 4  # the tiny config's latent and θ sizes
    entries = d * d + d * m + d * p + p * p + q * q + d
    reward_entries = d + m  # c^{s→r}, c^{a→r}: w4 = w5 = 0.3 (the structure recipe)
    expected = (0.1 * entries + 0.3 * reward_entries) / (1 + math.exp(-3.0))
    sparse = fnvae_loss(model, make_batch(True)).terms["sparse"].item()
    assert sparse == pytest.approx(expected, rel=1e-5)


def test_pixel_and_symbolic_modes_use_the_same_classes() -> None:
    sym, pix = make_model(False), make_model(True)
    assert type(sym) is type(pix) is FNVAE
    shared = ("masks", "change_factors", "dynamics", "decoder", "obs_predictor",
              "reward_decoder", "reward_predictor")
    for name in shared:
        assert type(getattr(sym, name)) is type(getattr(pix, name)), name
    assert type(sym.encoder).__name__ == "IdentityEncoder"
    assert type(pix.encoder).__name__ == "ConvEncoder"
    assert sym.state_inference is None and pix.state_inference is not None
    assert sym.dims.state_dim == 4 and pix.dims.state_dim == 6  # observed d vs latent_dim


@pytest.mark.parametrize("posterior", ["segment", "step"])
@pytest.mark.parametrize("pixels", [False, True])
def test_step_by_step_acting_matches_the_sequence_pass(pixels: bool, posterior: str) -> None:
    """Acting sees what training sees: on every step, the states too (the pixel state posterior
    is conditioned on the filtered θ^s in both, never on the segment's hindsight value)."""
    model = make_model(pixels, theta_posterior=posterior).eval()
    batch = make_batch(pixels, batch=2, steps=9)
    with torch.no_grad():
        seq, _ = model.observe(batch)
    carry = model.initial_carry(2)
    for t in range(9):
        prev_a = batch["action"][:, t - 1] if t else torch.zeros(2, 2)
        prev_r = batch["reward"][:, t - 1] if t else torch.zeros(2)
        out, carry = model.step(batch["obs"][:, t], prev_a, prev_r, batch["is_first"][:, t],
                                batch["change_point"][:, t], carry)
        assert torch.allclose(out.state, seq.states.mean[:, t], atol=1e-5), t
        assert torch.allclose(out.theta_s, seq.factors.theta_s_mean[:, t], atol=1e-5), t
        assert torch.allclose(out.theta_r, seq.factors.theta_r_mean[:, t], atol=1e-5), t


@pytest.mark.parametrize("pixels", [False, True])
def test_padded_slots_change_no_loss_term(pixels: bool) -> None:
    """An episode's final row (`is_last`) holds padding for its action and reward: whatever it
    holds, every term and the reward normalisation stay the same."""
    batch = make_batch(pixels, batch=2, steps=8, episode=4)
    batch["is_last"] = torch.zeros_like(batch["is_first"])
    batch["is_last"][:, [3, 7]] = True
    other = {key: value.clone() for key, value in batch.items()}
    other["action"][:, [3, 7]] = 0.9
    other["reward"][:, [3, 7]] = 1e3
    terms = []
    for run in (batch, other):
        model = make_model(pixels).train()
        model.fit_normalization(run)
        torch.manual_seed(1)  # the same posterior and mask draws
        terms.append({k: v.item() for k, v in fnvae_loss(model, run).terms.items()})
        terms[-1]["reward_loc"] = model.reward_loc.item()
        terms[-1]["reward_scale"] = model.reward_scale.item()
    assert terms[0] == pytest.approx(terms[1], rel=1e-6)


@pytest.mark.parametrize("pixels", [False, True])
def test_carry_splits_a_sequence_into_chunks(pixels: bool) -> None:
    model = make_model(pixels).eval()
    batch = make_batch(pixels, steps=6)
    first = {k: v[:, :4] for k, v in batch.items()}
    second = {k: v[:, 4:] for k, v in batch.items()}
    with torch.no_grad():
        whole, _ = model.observe(batch)
        a, carry = model.observe(first)
        b, _ = model.observe(second, carry)
    joined = torch.cat([a.factors.theta_r_mean, b.factors.theta_r_mean], 1)
    assert torch.allclose(joined, whole.factors.theta_r_mean, atol=1e-5)
    joined = torch.cat([a.states.mean, b.states.mean], 1)
    assert torch.allclose(joined[:, :3], whole.states.mean[:, :3], atol=1e-5)


def test_episode_start_resets_the_history_but_keeps_the_theta_chain() -> None:
    model = make_model(False).eval()
    batch = make_batch(False, batch=1, steps=6)
    other = {k: v.clone() for k, v in batch.items()}
    other["obs"][:, :3] += 5.0  # a different first episode
    with torch.no_grad():
        a, _ = model.observe(batch)
        b, _ = model.observe(other)
    history = model.change_factors.inference["s"].history
    hs = []
    for out, run in ((a, batch), (b, other)):
        x = torch.cat([out.features, out.prev_action, torch.zeros(1, 6, 1),
                       run["change_point"].float().unsqueeze(-1)], -1)
        zeros = torch.zeros(1, history.hidden_size)
        hs.append(history.scan(x, run["is_first"], zeros, zeros)[0])
    assert torch.equal(hs[0][:, 3:], hs[1][:, 3:])  # the LSTM forgot episode one at is_first
    assert not torch.allclose(hs[0][:, :3], hs[1][:, :3])
    # ...but θ_{m-1} carries it: the second episode is conditioned on the first one's θ
    track_a, track_b = a.factors.tracks["s"], b.factors.tracks["s"]
    assert torch.equal(track_a.prev[:, 3], track_a.mean[:, 2])
    assert not torch.allclose(track_a.mean[:, 3:], track_b.mean[:, 3:])
    assert track_a.has_prev[:, 3].all() and not track_a.has_prev[:, 0].any()


def test_discrete_theta_is_held_between_change_points_and_continuous_moves_each_step() -> None:
    model = make_model(False).train()
    out = fnvae_loss(model, make_batch(False, steps=6)).output.factors
    theta = out.theta_s[:, :, 0]
    assert torch.equal(theta[:, 0], theta[:, 2]) and torch.equal(theta[:, 3], theta[:, 5])
    assert not torch.equal(theta[:, 2], theta[:, 3])
    assert out.kl_rows[:, [2, 5]].all() and not out.kl_rows[:, [0, 1, 3, 4]].any()
    cont = fnvae_loss(model, make_batch(False, steps=6, continuous=True)).output.factors
    assert cont.kl_rows.all()
    assert torch.equal(cont.theta_s, cont.tracks["s"].sample)


@pytest.mark.parametrize("continuous", [False, True])
def test_the_cf_prior_runs_only_where_its_kl_is_paid_and_equals_the_every_row_prior(
    continuous: bool,
) -> None:
    model = make_model(False).train()
    out = model.observe(make_batch(False, steps=6, continuous=continuous))[0]
    factors, cf = out.factors, model.change_factors
    reference = copy.deepcopy(cf)
    seen: list[int] = []
    cf.dynamics_s.gaussian.net.register_forward_hook(
        lambda _module, args, _out: seen.append(args[0].shape[0]))
    parts = cf.kl_parts(factors, out.masks)["theta_s"]
    track = factors.tracks["s"]
    read = factors.kl_rows & track.has_prev
    assert seen == [int(read.sum())] and 0 < seen[0] < read.numel()
    every_mean, every_std = reference.dynamics_s(
        track.prev, track.has_prev, out.masks["theta_s_to_theta_s"])
    torch.testing.assert_close(parts[2][read], every_mean[read])
    torch.testing.assert_close(parts[3][read], every_std[read])
    assert (parts[2][~read] == 0).all() and (parts[3][~read] == 1).all()
    # x̄ of the blocked θ_{m-1} parents moves over every row with a θ_{m-1}, as before
    torch.testing.assert_close(cf.dynamics_s.gaussian.net.inputs.mean,
                               reference.dynamics_s.gaussian.net.inputs.mean)


def test_mixed_encoder_is_one_inference_network() -> None:
    model = make_model(True, mixed_theta_encoder=True)
    assert list(model.change_factors.inference) == ["sr"]
    out = fnvae_loss(model, make_batch(True))
    assert torch.isfinite(out.total) and set(out.terms) == PIXEL_TERMS
    assert out.output.factors.theta_s.shape[-1] == 4 and out.output.factors.theta_r.shape[-1] == 4


@pytest.mark.parametrize("kind", ["plain", "ma", "ema"])
def test_smoothness_variants(kind: str) -> None:
    theta = torch.tensor([[[0.0], [1.0], [3.0]]])
    # plain: |1-0|, |3-1|; ma(2): |1-0|, |3-0.5|; ema(0.5): v0 = 0, v1 = 0.5 → |1-0|, |3-0.5|
    expected = {"plain": 1.5, "ma": 1.75, "ema": 1.75}[kind]
    assert smoothness(theta, kind, window=2, beta=0.5).item() == pytest.approx(expected)
    model = make_model(False, smoothness=kind)
    assert torch.isfinite(fnvae_loss(model, make_batch(False)).terms["smooth"])


def test_bad_batches_say_what_to_fix() -> None:
    model = make_model(True)
    batch = make_batch(True)
    with pytest.raises(ValueError, match="lacks"):
        fnvae_loss(model, {k: v for k, v in batch.items() if k != "change_point"})
    with pytest.raises(ValueError, match="expected"):
        fnvae_loss(model, {**batch, "action": batch["action"][..., :1]})
    with pytest.raises(ValueError, match="uint8"):
        fnvae_loss(model, {**batch, "obs": batch["obs"].float()})
    with pytest.raises(ValueError, match="bool"):
        fnvae_loss(model, {**batch, "is_first": batch["is_first"].int()})


def test_config_defaults_are_the_appendix_values_but_the_structure_recipes() -> None:
    cfg = FNVAEConfig()
    paper = cfg.paper()  # the recipe's departures put back (docs/paper_map.md, departure 13)
    ks = (paper.k_rec, paper.k_pred, paper.k_kl, paper.k_sparse, paper.k_smooth)
    assert ks == (0.8, 0.8, 0.5, 0.1, 0.02)
    assert (paper.mask_warmup_steps, paper.segment_mates, paper.mask_gradient,
            paper.reward_mask_gradient) == (0, 0, "straight_through", "straight_through")
    assert (cfg.k_kl, cfg.k_sparse, cfg.mask_warmup_steps, cfg.segment_mates,
            cfg.mask_gradient, cfg.reward_mask_gradient, cfg.learning_rate) == (
        0.05, 0.5, 800, 16, "leave_one_out", "paired_contrast", 1e-3)
    assert cfg.k_kl_theta_s == paper.k_kl_theta_s == 0.5  # D.4's k3, after the mask warm-up
    assert cfg.k_kl_policy == paper.k_kl_policy == 0.5  # and in the policy phase
    assert replace(paper, **{name: getattr(cfg, name) for name in PAPER_VALUES}) == cfg
    weights = (paper.w_s_s, paper.w_a_s, paper.w_theta_s_s, paper.w_s_r, paper.w_a_r,
               paper.w_theta_s_theta_s, paper.w_theta_r_theta_r, paper.w_s_o)
    assert all(w == 0.1 for w in weights)
    assert (cfg.w_s_r, cfg.w_a_r) == (0.3, 0.3)  # the recipe's reward masks'; the rest D.4's
    assert cfg.latent_dim == 40 and cfg.lstm_hidden == 256 and cfg.inference_hidden == 256
    assert cfg.cf_dynamics_hidden == 512 and cfg.decoder_hidden == 512
    assert cfg.dynamics_hidden == 256  # per state dimension (departure 4)
    assert cfg.cnn_filters == (32, 64, 128, 256, 256) and cfg.cnn_kernels == (5, 3, 3, 3, 4)
    with pytest.raises(ValueError, match="smoothness"):
        FNVAEConfig(smoothness="wiggly")
    with pytest.raises(ValueError, match="segment_mates and mate_radius must be >= 0"):
        FNVAEConfig(segment_mates=-1)
    model = FNVAE(make_spec(True), FNVAEConfig(latent_dim=40))
    # D.4's 40 latent change factors, split between θ^s and θ^r; never the spec's 1 and 2 names
    assert model.dims.state_dim == 40 and (model.dims.theta_s_dim, model.dims.theta_r_dim) == (
        20, 20)


def test_the_theta_s_kl_takes_its_own_weight_once_the_mask_warm_up_is_over() -> None:
    model = make_model(False, k_kl=0.05, k_kl_theta_s=0.5, mask_warmup_steps=3)
    model.train()
    terms = fnvae_loss(model, make_batch(False)).terms
    assert terms["kl_theta_s"] > 0 and terms["kl_theta_r"] > 0
    totals = []
    for step in (0, 3):  # inside the warm-up (θ^s at k_kl), then after it (at k_kl_theta_s)
        model.anneal(step)
        totals.append(weighted_total(terms, model))
    moved = totals[1] - totals[0]
    torch.testing.assert_close(moved, (0.5 - 0.05) * terms["kl_theta_s"])  # θ^r's stays


def test_every_kl_takes_the_policy_phase_weight_once_the_graph_is_fixed() -> None:
    model = make_model(True, k_kl=0.05, k_kl_theta_s=0.5, k_kl_policy=0.3, mask_warmup_steps=3)
    model.train()
    all_terms = fnvae_loss(model, make_batch(True)).terms
    terms = {name: value for name, value in all_terms.items() if name.startswith("kl_")}
    assert sorted(terms) == ["kl_s", "kl_theta_r", "kl_theta_s"]
    model.anneal(3)
    searching = weighted_total(terms, model)
    model.freeze_graph()  # initialisation over: the policy phase
    moved = weighted_total(terms, model) - searching
    expected = (0.3 - 0.5) * terms["kl_theta_s"] + (0.3 - 0.05) * (
        terms["kl_theta_r"] + terms["kl_s"])
    torch.testing.assert_close(moved, expected)


def test_repr_lists_parts_and_parameter_counts() -> None:
    model = make_model(True)
    text = repr(model)
    for name, module in model.named_children():
        count = sum(p.numel() for p in module.parameters())
        assert name in text and f"{count:,}" in text
    assert f"params={sum(p.numel() for p in model.parameters()):,}" in text


def test_param_groups_give_masks_their_own_learning_rate() -> None:
    model = make_model(False)
    groups = model.param_groups()
    assert [g["lr"] for g in groups] == [model.config.learning_rate, 1e-2]
    counted = sum(p.numel() for g in groups for p in g["params"])  # type: ignore[attr-defined]
    assert counted == sum(p.numel() for p in model.parameters())


def test_normalization_from_a_batch() -> None:
    model = make_model(False)
    batch = make_batch(False, batch=4, steps=6)
    batch["reward"] = batch["reward"] * 10 + 3
    model.fit_normalization(batch)
    assert model.reward_loc.item() == pytest.approx(batch["reward"].mean().item(), rel=1e-5)
    normed = model.encode(batch["obs"])
    assert normed.flatten(0, 1).mean(0).abs().max().item() < 1e-5
    sparse = {**batch, "reward": torch.zeros_like(batch["reward"])}  # no success yet
    model.fit_normalization(sparse)
    assert model.reward_scale.item() == 1.0
    assert model.normalize_reward(torch.ones(1)).item() == 1.0
