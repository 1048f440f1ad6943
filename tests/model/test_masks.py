"""Causal masks: a blocked parent has no effect; relaxation, threshold, annealing, freezing."""

from __future__ import annotations

import pytest
import torch
from fnvae_helpers import make_batch, make_model

from pixel_fans.model import FNVAE, FNVAEConfig
from pixel_fans.model.batch import valid_actions
from pixel_fans.model.losses import gaussian_nll
from pixel_fans.model.masks import gumbel_sigmoid, linear_temperature
from pixel_fans.model.objective import fnvae_loss

BLOCKED = -10.0


def _block(model: FNVAE, key: str, child: int, parent: int) -> None:
    with torch.no_grad():
        model.masks.logits[key][child, parent] = BLOCKED


def _inputs(model: FNVAE, n: int = 5) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(1)
    dims = model.dims
    return (torch.randn(n, dims.state_dim, generator=gen),
            torch.randn(n, dims.action_dim, generator=gen),
            torch.randn(n, dims.theta_s_dim, generator=gen))


@pytest.mark.parametrize(("key", "slot", "parent"), [
    ("s_to_s", 0, 2), ("a_to_s", 1, 1), ("theta_s_to_s", 2, 0),
])
@pytest.mark.parametrize("frozen", [False, True])
def test_blocked_parent_leaves_the_child_of_the_state_dynamics_unchanged(
    key: str, slot: int, parent: int, frozen: bool
) -> None:
    model = make_model(False)
    child = 1
    _block(model, key, child, parent)
    if frozen:  # training mode with the graph fixed (updateG = False) reads binary masks too
        model.freeze_graph()
    else:
        model.eval()
    inputs = list(_inputs(model))
    mean, std = model.transition(*inputs)
    inputs[slot] = inputs[slot].clone()
    inputs[slot][:, parent] += 3.0
    mean2, std2 = model.transition(*inputs)
    assert torch.equal(mean[:, child], mean2[:, child])
    assert torch.equal(std[:, child], std2[:, child])
    others = [i for i in range(model.dims.state_dim) if i != child]
    assert not torch.allclose(mean[:, others], mean2[:, others])  # the unblocked children do see it


@pytest.mark.parametrize(("key", "slot", "parent"), [("s_to_r", 0, 3), ("a_to_r", 1, 0)])
def test_blocked_parent_of_the_reward_has_no_effect(key: str, slot: int, parent: int) -> None:
    model = make_model(False).eval()
    s, a, _ = _inputs(model)
    theta_r = torch.randn(s.shape[0], model.dims.theta_r_dim)
    changed = [s.clone(), a.clone()]
    changed[slot][:, parent] += 3.0
    _block(model, key, 0, parent)
    assert torch.equal(model.reward(*changed, theta_r)[0], model.reward(s, a, theta_r)[0])
    with torch.no_grad():  # the same parent through an open edge does change the reward
        model.masks.logits[key][0, parent] = 3.0
    assert not torch.equal(model.reward(*changed, theta_r)[0], model.reward(s, a, theta_r)[0])


@pytest.mark.parametrize("group", ["s", "r"])
def test_blocked_change_factor_parent_has_no_effect(group: str) -> None:
    model = make_model(False, theta_s_dim=2, theta_r_dim=3).eval()
    key = f"theta_{group}_to_theta_{group}"
    net = getattr(model.change_factors, f"dynamics_{group}")
    size = model.masks.logits[key].shape[0]
    _block(model, key, 0, 1)
    masks = {k: model.masks.binary(k) for k in model.masks.specs}
    prev = torch.randn(4, size)
    has = torch.ones(4, dtype=torch.bool)
    mean, _ = net(prev, has, masks[key])
    prev2 = prev.clone()
    prev2[:, 1] += 3.0
    mean2, _ = net(prev2, has, masks[key])
    assert torch.equal(mean[:, 0], mean2[:, 0]) and not torch.allclose(mean[:, 1:], mean2[:, 1:])


def test_blocked_state_has_no_effect_on_the_observation() -> None:
    model = make_model(True).eval()
    _block(model, "s_to_o", 0, 3)
    s = torch.randn(2, model.dims.state_dim)
    s2 = s.clone()
    s2[:, 3] += 3.0
    assert torch.equal(model.decode(s), model.decode(s2))
    s2[:, 2] += 3.0
    assert not torch.equal(model.decode(s), model.decode(s2))


def test_masks_start_dense_and_read_binary_by_the_threshold() -> None:
    model = make_model(False)
    probs = model.masks.probs("s_to_s")
    assert torch.all(probs > 0.9)
    with torch.no_grad():
        model.masks.logits["s_to_s"][0, 0] = 0.01   # σ just above 0.5
        model.masks.logits["s_to_s"][0, 1] = -0.01  # just below
    binary = model.masks.binary("s_to_s")
    assert binary[0, 0] == 1 and binary[0, 1] == 0
    model.train()
    hard = model.masks.sample((3,))["s_to_s"]  # straight-through: 0/1 forward, relaxed gradient
    assert hard.shape == (3, 4, 4) and set(hard.detach().unique().tolist()) <= {0.0, 1.0}
    hard.sum().backward()
    assert model.masks.logits["s_to_s"].grad is not None
    assert model.masks.logits["s_to_s"].grad.abs().sum() > 0
    soft_model = make_model(False, mask_gradient="relaxed")
    soft = soft_model.masks.sample()["s_to_s"]
    assert torch.all((soft > 0) & (soft < 1))


def test_hard_training_masks_are_bernoulli_draws_of_the_edge_probability() -> None:
    torch.manual_seed(0)
    logits = torch.full((20000,), 1.0)
    edge = torch.sigmoid(torch.tensor(1.0)).item()
    for tau in (0.2, 1.0):  # the hard draw's law does not depend on the temperature
        draw = gumbel_sigmoid(logits, tau, hard=True)
        assert draw.mean().item() == pytest.approx(edge, abs=0.02)


def test_gumbel_sigmoid_is_a_relaxed_bernoulli_of_the_edge_probability() -> None:
    torch.manual_seed(0)
    logits = torch.full((20000,), 1.0)
    cold = gumbel_sigmoid(logits, 0.05)
    edge = torch.sigmoid(torch.tensor(1.0)).item()
    assert cold.gt(0.5).float().mean().item() == pytest.approx(edge, abs=0.02)
    warm = gumbel_sigmoid(logits, 1.0)
    assert warm.sub(0.5).abs().mean() < cold.sub(0.5).abs().mean()  # a higher τ is softer


def test_temperature_anneals_linearly_then_stays() -> None:
    model = make_model(False, mask_tau_start=1.0, mask_tau_end=0.2, mask_anneal_steps=100)
    assert model.anneal(0) == pytest.approx(1.0)
    assert model.anneal(50) == pytest.approx(0.6)
    assert model.anneal(500) == pytest.approx(0.2)
    assert model.masks.temperature.item() == pytest.approx(0.2)
    assert linear_temperature(10, 1.0, 0.5, 0) == 0.5


def test_freeze_graph_stops_mask_gradients() -> None:
    model = make_model(False)
    model.freeze_graph()
    assert all(not p.requires_grad for p in model.masks.parameters())
    assert len(model.param_groups()) == 1
    sample = model.masks.sample()
    assert all(torch.equal(sample[k], model.masks.binary(k)) for k in sample)


def test_without_learned_masks_everything_is_connected_and_costs_nothing() -> None:
    model = make_model(False, learn_masks=False)
    assert all(torch.all(m == 1) for m in model.masks.sample().values())
    assert model.masks.sparsity().item() == 0.0


def test_warmup_fits_the_networks_before_the_graph_is_learned() -> None:
    model = make_model(False, mask_warmup_steps=5, mask_anneal_steps=10,
                       mask_tau_start=1.0, mask_tau_end=0.2)
    batch = make_batch(False)
    assert model.masks.warming_up.item()  # before any anneal call, too
    assert model.anneal(4) == pytest.approx(1.0)
    out = fnvae_loss(model, batch)
    assert out.terms["sparse"].item() == 0.0
    out.total.backward()
    assert all(p.grad is None for p in model.masks.parameters())
    assert model.dynamics.gaussian.net.w1.grad is not None
    model.zero_grad()

    assert model.anneal(5) == pytest.approx(1.0)  # the temperature anneal starts after it
    assert not model.masks.warming_up.item()
    out = fnvae_loss(model, batch)
    assert out.terms["sparse"].item() > 0.0
    out.total.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.masks.parameters())
    assert model.anneal(10) == pytest.approx(0.6)


def test_parent_means_move_while_the_graph_is_learned_and_stop_once_frozen() -> None:
    model = make_model(False, mask_warmup_steps=5)
    batch = make_batch(False)
    inputs = model.dynamics.gaussian.net.inputs
    model.anneal(0)
    before = inputs.mean.clone()
    fnvae_loss(model, batch)  # during the warm-up
    moved = inputs.mean.clone()
    assert not torch.equal(before, moved)
    model.freeze_graph()
    fnvae_loss(model, batch)
    assert torch.equal(inputs.mean, moved)


def test_parent_means_leave_out_the_placeholders_of_missing_parents() -> None:
    """Rows with no previous segment hold zeros for θ_{m-1}: they must not pull the mean that
    stands in for a blocked θ_{m-1} parent towards 0."""
    model = make_model(False).train()
    dynamics = model.change_factors.dynamics_s
    inputs = dynamics.gaussian.net.inputs
    theta_prev = torch.full((6, 4), 2.0)
    has_prev = torch.tensor([True, True, True, False, False, False])
    theta_prev[~has_prev] = 0.0
    dynamics(theta_prev, has_prev, torch.ones(4, 4))
    expected = inputs.momentum * 2.0  # one step of the running mean from 0 towards 2
    assert torch.allclose(inputs.mean, torch.full((4,), expected))
    dynamics(torch.zeros(2, 4), torch.zeros(2, dtype=torch.bool), torch.ones(4, 4))
    assert torch.allclose(inputs.mean, torch.full((4,), expected))  # nothing real: unmoved


def test_contrast_gradient_is_the_loss_gap_between_steps_with_and_without_the_edge() -> None:
    model = make_model(False, mask_gradient="contrast")
    model.train()
    logits = model.masks.logits["s_to_r"]  # (1 child: r, 4 parents)
    # 4 steps; parent 0 drawn at steps 0 and 1 (loss 1, 2), absent at 2 and 3 (loss 5, 6);
    # parent 1 drawn everywhere: no contrast to measure, no gradient.
    draws = torch.zeros(1, 4, 1, 4)
    draws[0, :2, 0, 0] = 1.0
    draws[0, :, 0, 1] = 1.0
    loss = torch.tensor([1.0, 2.0, 5.0, 6.0]).reshape(1, 4, 1)
    valid = torch.ones(1, 4, dtype=torch.bool)
    term = model.masks.contrast_surrogate("s_to_r", loss, draws, valid, scale=0.5)
    assert term.item() == 0.0
    term.backward()
    assert logits.grad is not None
    gap = (1.0 + 2.0) / 2 - (5.0 + 6.0) / 2  # mean loss with the edge - without: -4
    assert logits.grad[0, 0].item() == pytest.approx(0.5 * gap)  # ∂loss/∂p, on the logit
    assert logits.grad[0, 1].item() == 0.0
    # a step outside `valid` does not count
    logits.grad = None
    valid[0, 3] = False
    model.masks.contrast_surrogate("s_to_r", loss, draws, valid, scale=1.0).backward()
    assert logits.grad[0, 0].item() == pytest.approx(1.5 - 5.0)
    # the L1 term's gradient is then w_i per edge (∂/∂p) as well
    logits.grad = None
    model.masks.sparsity().backward()
    assert torch.allclose(logits.grad, torch.full_like(logits, model.config.w_s_r))


@pytest.mark.parametrize("pixels", [False, True])
def test_contrast_mode_draws_hard_masks_without_gradient_and_learns_through_the_loss(
    pixels: bool,
) -> None:
    model = make_model(pixels, mask_gradient="contrast")
    model.train()
    sample = model.masks.sample((2, 3))
    assert all(not m.requires_grad for m in sample.values())
    assert set(sample["s_to_s"].unique().tolist()) <= {0.0, 1.0}
    out = fnvae_loss(model, make_batch(pixels))
    assert out.terms["mask_contrast"].item() == 0.0
    out.total.backward()
    for key, logits in model.masks.logits.items():
        assert logits.grad is not None and torch.isfinite(logits.grad).all(), key
    assert model.masks.logits["s_to_s"].grad.abs().sum() > 0
    if pixels:
        assert model.masks.logits["s_to_o"].grad.abs().sum() > 0
    model.eval()  # evaluation reads binary masks and adds no contrast term
    assert "mask_contrast" not in fnvae_loss(model, make_batch(pixels)).terms


@pytest.mark.parametrize("pixels", [False, True])
def test_the_reward_masks_learn_by_paired_contrast_and_the_others_by_leave_one_out_by_default(
    pixels: bool,
) -> None:
    # the defaults' gradients (tiny() keeps them); edges at σ 0.5, so that every edge is drawn
    # on at some steps and off at others
    model = make_model(pixels, mask_init_logit=0.0)
    assert (model.config.mask_gradient, model.config.reward_mask_gradient) == (
        "leave_one_out", "paired_contrast")
    model.train()
    sample = model.masks.sample((2, 3))
    assert not sample["s_to_r"].requires_grad and not sample["a_to_r"].requires_grad
    assert sample["s_to_s"].requires_grad and sample["theta_s_to_s"].requires_grad
    assert [model.masks.contrasting(key) for key in ("s_to_r", "a_to_r", "s_to_s")] == [
        True, True, False]
    out = fnvae_loss(model, make_batch(pixels))
    out.total.backward()
    logits = model.masks.logits
    for key in logits:
        assert logits[key].grad is not None and logits[key].grad.abs().sum() > 0, key
    # the L1 term's logit gradient: w_i (∂/∂p) on a contrast mask, w_i·σ'(l) on the others
    for key in logits:
        logits[key].grad = None
    model.masks.sparsity().backward()
    slope = torch.sigmoid(torch.tensor(model.config.mask_init_logit))
    slope = (slope * (1 - slope)).item()
    assert torch.allclose(logits["s_to_r"].grad, torch.full_like(logits["s_to_r"],
                                                                 model.config.w_s_r))
    assert torch.allclose(logits["s_to_s"].grad, torch.full_like(logits["s_to_s"],
                                                                 model.config.w_s_s * slope))


def test_paired_contrast_gradient_is_the_reward_loss_with_each_edge_forced_on_minus_off() -> None:
    model = make_model(False, reward_mask_gradient="paired_contrast", mask_init_logit=0.0)
    model.train()
    batch = make_batch(False)
    torch.manual_seed(3)
    out = fnvae_loss(model, batch)
    assert out.terms["mask_contrast"].item() == 0.0
    out.total.backward()
    grad = model.masks.logits["s_to_r"].grad
    # by hand, from the same pass's draws: the rec_rw NLL with edge s_j forced on minus off,
    # averaged over the acted steps; the logit's gradient is k1·gap + k4·w4 (both ∂/∂p)
    cfg, seq = model.config, out.output
    s, theta_r = seq.states.sample.detach(), seq.factors.theta_r.detach()
    action, reward = batch["action"], model.normalize_reward(batch["reward"])
    acted = valid_actions(batch)
    gaps = []
    for j in range(model.dims.state_dim):
        sides = []
        for value in (1.0, 0.0):
            forced = seq.masks["s_to_r"].clone()
            forced[..., j] = value
            with torch.no_grad():
                mean, std = model.reward_decoder(s, action, theta_r,
                                                 {**seq.masks, "s_to_r": forced}, acted,
                                                 track=False)
            sides.append(gaussian_nll(reward, mean, std)[acted].mean().item())
        gaps.append(sides[0] - sides[1])
    expected = torch.tensor(gaps) * cfg.k_rec + cfg.k_sparse * cfg.w_s_r
    assert torch.allclose(grad[0], expected, rtol=1e-4, atol=1e-6)
    assert any(abs(gap) > 1e-4 for gap in gaps)  # the edges do change the reward's loss
    # the scoring passes leave the masked inputs' running means as the plain contrast's pass does
    plain = make_model(False, reward_mask_gradient="contrast", mask_init_logit=0.0).train()
    model = make_model(False, reward_mask_gradient="paired_contrast", mask_init_logit=0.0).train()
    for each in (plain, model):
        torch.manual_seed(3)
        fnvae_loss(each, batch)
    for name in ("states_in", "actions_in"):
        moved, once = (getattr(each.reward_decoder, name).mean for each in (model, plain))
        assert moved.abs().sum() > 0 and torch.equal(moved, once)
    with pytest.raises(ValueError, match="reward masks only"):
        FNVAEConfig(mask_gradient="paired_contrast")


def test_one_gradient_for_every_mask_when_the_reward_masks_are_given_the_same() -> None:
    model = make_model(False, reward_mask_gradient="leave_one_out")
    model.train()
    assert not any(model.masks.contrasting(key) for key in model.masks.logits)
    reward_groups = [tuple(keys) for keys in model.masks.child_groups if "s_to_r" in keys]
    assert reward_groups == [("s_to_r", "a_to_r")]  # judged given each other
    assert "mask_contrast" not in fnvae_loss(model, make_batch(False)).terms
    with pytest.raises(ValueError, match="reward_mask_gradient"):
        make_model(False, reward_mask_gradient="gumbel")


def test_leave_one_out_judges_each_edge_only_where_the_childs_other_parents_were_drawn() -> None:
    model = make_model(False, mask_gradient="leave_one_out")
    model.train()
    logits = model.masks.logits
    with torch.no_grad():  # state 0's present parents: s0, s1 (s→s) and a0 (a→s); s2 absent
        for key in ("s_to_s", "a_to_s", "theta_s_to_s"):
            logits[key][0].fill_(BLOCKED)
        logits["s_to_s"][0, :2] = 0.5
        logits["a_to_s"][0, 0] = 0.5
        logits["s_to_s"][0, 2] = -0.5
    torch.manual_seed(0)
    draws = model.masks.sample((4000,))
    s0, s1, s2 = (draws["s_to_s"][:, 0, j] for j in range(3))
    a0 = draws["a_to_s"][:, 0, 0]
    assert set(draws["s_to_s"].detach().unique().tolist()) <= {0.0, 1.0}
    assert s0.detach().mean().item() == pytest.approx(torch.sigmoid(torch.tensor(0.5)).item(),
                                                      abs=0.03)  # the draws of straight-through

    def gradient(edge: torch.Tensor, key: str, steps: torch.Tensor) -> float:
        return torch.autograd.grad((edge * steps).sum(), logits[key], retain_graph=True)[0][
            0].abs().sum().item()

    for edge, key, others in ((s0, "s_to_s", s1 * a0), (s1, "s_to_s", s0 * a0),
                              (a0, "a_to_s", s0 * s1), (s2, "s_to_s", s0 * s1 * a0)):
        others = others.detach()  # the steps where every other present parent was drawn
        assert gradient(edge, key, 1.0 - others) == 0.0
        assert gradient(edge, key, others) > 0.0
    model.eval()  # evaluation reads the binary masks
    assert torch.equal(model.masks.sample()["s_to_s"], model.masks.binary("s_to_s"))
