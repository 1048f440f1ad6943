"""The causal masks C^{·→·} as learnable logits with a Gumbel-sigmoid relaxation.

Each mask is a `(children, parents)` matrix of logits `l`; rows are the affected variables and
columns their possible parents, the layout of graph.json. Its edge probability is σ(l).

- Training (and the graph not frozen): a relaxed sample σ((l + log u − log(1 − u)) / τ),
  u ~ U(0, 1) — the binary-concrete / Gumbel-sigmoid relaxation — drawn independently for every
  step of the batch (`sample(shape)`). With `mask_gradient = "straight_through"` the
  forward pass uses the hard sample 1(relaxed > 0.5), which is exactly Bernoulli(σ(l)), and the
  gradient is the relaxed one; `"relaxed"` uses the soft sample itself. Why hard draws: with a
  soft mask M the networks can undo the L1 pressure by scaling up the weights behind M (only M·w
  is identified), while a parent that is sometimes absent must be either needed or ignored.
  (Measured on the linear-Gaussian sanity process, hard draws alone did not prune the spurious
  θ^s edges; hard draws with `MaskedInput` did.) The temperature τ is annealed linearly from
  `mask_tau_start` to `mask_tau_end` over `mask_anneal_steps` updates by `GraphMasks.anneal`.
- `mask_gradient = "contrast"`: the same hard draws carry no gradient; instead, since every step
  draws its own graph, the loss of child i at the steps where edge j→i was drawn and at those
  where it was not estimates ∂E[L]/∂p = E[L | edge] − E[L | no edge] (`contrast_surrogate`; the
  estimator of ENCO, Lippe et al. 2022), and the logit moves by that derivative plus the L1
  weight's, both taken with respect to the edge probability p = σ(l) — the natural gradient of a
  Bernoulli logit, whose Fisher information is σ'(l). Two traps of the straight-through gradient
  go away: the gradient of a needed parent that the networks have fit is ≈ 0 to first order, so
  the L1 term alone can erode it; and a logit that saturated early (σ' ≈ 0) never moves again, so
  a proxy parent (one that helped only on the steps that dropped the true one, before those
  became rare) stays. Here an edge stays while its measured benefit exceeds its L1 weight.
- `mask_gradient = "leave_one_out"` (default): the straight-through draws and gradient, but the
  gradient to edge j→i is kept only at the steps where every other present parent of child i
  (σ(l) above the threshold, over all the masks whose rows are i: a state's parents span
  C^{s→s}, C^{a→s} and C^{θs→s}) was drawn (`leave_one_out`). Independent draws judge an edge
  averaged over its siblings' absences: a state that merely correlates with a reward parent
  helps at every step that drops the parent, and that help outweighs its L1 weight while the
  parent's logit sits near σ 0.95; meanwhile the parent's own benefit, measured with the proxy
  present, barely exceeds its L1 weight, so both stay. Judged given the other parents, the
  proxy's benefit is zero.
- Per group: the reward masks c^{s→r}, c^{a→r} learn by `reward_mask_gradient` (default
  `paired_contrast`, below, with their L1 weights w4 = w5 = 0.3), the others by
  `mask_gradient` (default `leave_one_out`). On the reward, leave-one-out still kept a state
  that predicts a reward parent in place of the parent (c^{s→r} F1 0.00 on a generated process
  and on `examples/factored_process.py`), most likely by the first trap above: once the
  networks fit the proxy, the parent's straight-through gradient is ≈ 0 and the L1 term erodes
  it. Contrast measures each edge's benefit directly and recovered both (1.00); on the dynamics
  masks it left them dense (docs/structure.md).
- `reward_mask_gradient = "paired_contrast"`: the contrast's gradient, but each reward edge's gap
  is measured with the edge forced on and forced off at the same steps, every other edge as
  drawn (`objective.paired_reward_gaps`, no gradient; one side is the drawn graph, so d + m
  extra passes of the reward head), then applied by `gap_surrogate`. The unpaired gap compares
  different steps, so its noise is the spread of the loss over the batch, not the edge's effect;
  with it, non-parents of the reward stayed above the threshold on two generated processes
  where the paired gap pruned them (docs/structure.md, session 33).
- Warm-up: for the first `mask_warmup_steps` updates the draws come from detached logits and
  the sparsity term is zero, so the networks fit before any edge is judged; the anneal starts
  after it. Judged from the first update, an unfitted network gains nothing from a true parent,
  and a strong L1 prunes it for good (a pruned edge is rarely drawn, so rarely tested).
- Evaluation, or after `freeze()` (Alg. A1 with updateG = False): the binary mask
  1(σ(l) > `mask_threshold`), so a pruned parent has exactly no effect.

A masked input is c ⊙ x + (1 − c) ⊙ x̄ (`MaskedInput`), where x̄ is a running mean of the parent:
a pruned parent is held at its average, a constant, so it has no effect. The paper's plain c ⊙ x
sets it to 0 instead, which is a large shift for an input that is not centred — a latent θ drifts
to an arbitrary offset (4 in our runs) — so every dropped draw of a useless θ edge looked costly
and the likelihood kept the edge; held at its mean, a useless parent costs nothing to drop.

Masks start dense (logit `mask_init_logit` = 3, σ ≈ 0.95) and the L1 term of Eq. A6/A12, on the
probabilities σ(l), prunes them. With `learn_masks=False` (the ablation without structure) every
mask is fixed to 1 and costs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pixel_fans.model.config import FNVAEConfig, ModelDims

REWARD_MASKS = ("s_to_r", "a_to_r")
"""The keys of c^{s→r} and c^{a→r}, which learn by `FNVAEConfig.reward_mask_gradient`."""
CONTRAST_GRADIENTS = ("contrast", "paired_contrast")
"""The mask gradients whose hard draws carry no gradient: the logits learn by a loss gap."""


@dataclass(frozen=True)
class MaskSpec:
    """One mask: its key in the module, its graph.json name, sparsity weight and shape."""

    key: str
    """Attribute-safe key (`s_to_s`)."""
    name: str
    """graph.json name (`s->s`)."""
    weight: float
    """w_i of Eq. A6/A12."""
    rows: tuple[str, ...]
    """Children (the affected variables)."""
    cols: tuple[str, ...]
    """Parents."""


def variable_names(prefix: str, count: int) -> tuple[str, ...]:
    """`s0, s1, ...`-style names."""
    return tuple(f"{prefix}{i}" for i in range(count))


def mask_specs(dims: ModelDims, config: FNVAEConfig) -> tuple[MaskSpec, ...]:
    """Every mask the model learns, in graph.json order (`s->o` in pixel mode only)."""
    s = variable_names("s", dims.state_dim)
    a = variable_names("a", dims.action_dim)
    ts = variable_names("theta_s", dims.theta_s_dim)
    tr = variable_names("theta_r", dims.theta_r_dim)
    specs = [
        MaskSpec("s_to_s", "s->s", config.w_s_s, s, s),
        MaskSpec("a_to_s", "a->s", config.w_a_s, s, a),
        MaskSpec("theta_s_to_s", "theta_s->s", config.w_theta_s_s, s, ts),
        MaskSpec("s_to_r", "s->r", config.w_s_r, ("r",), s),
        MaskSpec("a_to_r", "a->r", config.w_a_r, ("r",), a),
        MaskSpec("theta_s_to_theta_s", "theta_s->theta_s", config.w_theta_s_theta_s, ts, ts),
        MaskSpec("theta_r_to_theta_r", "theta_r->theta_r", config.w_theta_r_theta_r, tr, tr),
    ]
    if dims.pixels:
        specs.append(MaskSpec("s_to_o", "s->o", config.w_s_o, ("o",), s))
    return tuple(specs)


def gumbel_sigmoid(logits: torch.Tensor, temperature: float, hard: bool = False) -> torch.Tensor:
    """A relaxed Bernoulli(σ(logits)) sample in (0, 1); `hard`: the 0/1 sample in the forward
    pass with the relaxed sample's gradient (straight-through)."""
    u = torch.rand_like(logits).clamp_(1e-6, 1.0 - 1e-6)
    noise = torch.log(u) - torch.log1p(-u)
    soft = torch.sigmoid((logits + noise) / temperature)
    if not hard:
        return soft
    return (soft > 0.5).to(soft.dtype) + (soft - soft.detach())  # exactly 0/1 forward


def leave_one_out(draws: dict[str, torch.Tensor], present: dict[str, torch.Tensor],
                  groups: list[list[str]]) -> dict[str, torch.Tensor]:
    """Straight-through draws `(..., rows, cols)` whose gradient to edge j→i is kept only at the
    steps where every other present parent of child i (`present`: σ(l) > threshold) was drawn:
    the edge's benefit given the parents the graph has now, not averaged over their absences.
    `groups`: the keys of masks whose rows are the same children (a state's parents span
    C^{s→s}, C^{a→s} and C^{θs→s})."""
    gated = {}
    for keys in groups:
        hard = {key: draws[key].detach() for key in keys}
        missing = {key: present[key] * (1.0 - hard[key]) for key in keys}
        row_missing = sum(m.sum(-1, keepdim=True) for m in missing.values())
        for key in keys:
            others_drawn = (row_missing - missing[key]) < 0.5
            gated[key] = hard[key] + others_drawn * (draws[key] - hard[key])
    return gated


def linear_temperature(step: int, start: float, end: float, steps: int) -> float:
    """τ after `step` updates: linear from `start` to `end` over `steps`, then `end`."""
    if steps <= 0:
        return end
    frac = min(max(step, 0) / steps, 1.0)
    return start + (end - start) * frac


class MaskedInput(nn.Module):
    """x `(..., in)`, mask `(..., in)` → mask ⊙ x + (1 − mask) ⊙ x̄ with x̄ the running mean of x.

    x̄ is a buffer that moves (momentum `momentum`, like BatchNorm's statistics) only while the
    graph is being learned — training mode, before `freeze()`; in eval mode and once the graph
    is frozen it is fixed, so a blocked parent gives a constant input.
    """

    mean: torch.Tensor
    tracking: torch.Tensor

    def __init__(self, dim: int, momentum: float = 0.02) -> None:
        super().__init__()
        self.momentum = momentum
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("tracking", torch.tensor(True))

    def freeze(self) -> None:
        """Stop moving x̄ (the graph is fixed from now on)."""
        self.tracking.fill_(False)

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, valid: torch.Tensor | None = None,
        track: bool = True,
    ) -> torch.Tensor:
        """valid: bool over x's leading dims, the rows whose values are real inputs (others,
        e.g. the zero stand-in for a missing previous state, stay out of x̄); None: all.
        track: False leaves x̄ where it is (a pass that only scores, like a paired contrast's)."""
        if track:
            self.track(x, valid)
        # A copy: a later call in the same forward pass moves the buffer in place.
        return x * mask + (1.0 - mask) * self.mean.clone()

    def track(self, x: torch.Tensor, valid: torch.Tensor | None = None) -> None:
        """Move x̄ towards the mean of the `valid` rows of x `(..., in)`, as `forward` does."""
        if self.training and bool(self.tracking):
            with torch.no_grad():
                rows = x.reshape(-1, x.shape[-1])
                if valid is not None:
                    rows = rows[valid.reshape(-1)]
                if rows.shape[0]:
                    self.mean.lerp_(rows.mean(0).to(self.mean), self.momentum)


class GraphMasks(nn.Module):
    """All masks of the FN-VAE; `sample()` gives the matrices the networks multiply inputs by."""

    temperature: torch.Tensor
    frozen: torch.Tensor
    warming_up: torch.Tensor

    def __init__(self, dims: ModelDims, config: FNVAEConfig) -> None:
        super().__init__()
        self.config = config
        self.specs = {spec.key: spec for spec in mask_specs(dims, config)}
        self.logits = nn.ParameterDict(
            {
                key: nn.Parameter(torch.full((len(s.rows), len(s.cols)), config.mask_init_logit))
                for key, s in self.specs.items()
            }
        )
        if not config.learn_masks:
            self.logits.requires_grad_(False)
        self.register_buffer("temperature", torch.tensor(config.mask_tau_start))
        self.register_buffer("frozen", torch.tensor(False))
        self.register_buffer("warming_up", torch.tensor(config.mask_warmup_steps > 0))
        children: dict[tuple[str, ...], list[str]] = {}
        for key, spec in self.specs.items():
            children.setdefault(spec.rows, []).append(key)
        self.gradient = {key: config.reward_mask_gradient if key in REWARD_MASKS
                         else config.mask_gradient for key in self.specs}
        """How each mask's logits learn: `reward_mask_gradient` for c^{s→r}, c^{a→r}, else
        `mask_gradient`."""
        self.child_groups = [keys for keys in children.values()
                             if all(self.gradient[key] == "leave_one_out" for key in keys)]
        """Keys of the masks whose rows are the same children, for `leave_one_out`."""

    def anneal(self, step: int) -> float:
        """Set the warm-up flag and the relaxation temperature for update `step`; returns τ."""
        c = self.config
        self.warming_up.fill_(step < c.mask_warmup_steps)
        tau = linear_temperature(step - c.mask_warmup_steps, c.mask_tau_start, c.mask_tau_end,
                                 c.mask_anneal_steps)
        self.temperature.fill_(tau)
        return tau

    def freeze(self) -> None:
        """Fix the graph (updateG = False): binary masks from now on, no gradient to logits."""
        self.frozen.fill_(True)
        self.logits.requires_grad_(False)

    def probs(self, key: str) -> torch.Tensor:
        """Edge probabilities σ(l) `(rows, cols)` (ones when masks are not learned)."""
        logits = self.logits[key]
        if not self.config.learn_masks:
            return torch.ones_like(logits)
        return torch.sigmoid(logits)

    def binary(self, key: str) -> torch.Tensor:
        """The binary mask `(rows, cols)` read by the threshold."""
        return (self.probs(key) > self.config.mask_threshold).to(self.logits[key].dtype)

    @property
    def relaxed(self) -> bool:
        """Whether `sample` draws relaxed masks (training, graph learned and not frozen)."""
        return self.config.learn_masks and self.training and not bool(self.frozen)

    def sample(self, shape: tuple[int, ...] = ()) -> dict[str, torch.Tensor]:
        """The masks the networks use in this forward pass, by key: relaxed draws of shape
        `(*shape, rows, cols)` when `relaxed`, else the `(rows, cols)` binary (or all-ones) mask."""
        out = {}
        for key, logits in self.logits.items():
            if not self.config.learn_masks:
                out[key] = torch.ones_like(logits)
            elif self.relaxed:
                detached = bool(self.warming_up) or self.gradient[key] in CONTRAST_GRADIENTS
                logits = logits.detach() if detached else logits
                out[key] = gumbel_sigmoid(logits.expand(*shape, *logits.shape),
                                          float(self.temperature),
                                          self.gradient[key] != "relaxed")
            else:
                out[key] = self.binary(key)
        if self.relaxed and not bool(self.warming_up):  # warm-up draws carry no gradient
            present = {key: self.binary(key) for key in out}  # thresholded: no gradient
            out.update(leave_one_out(out, present, self.child_groups))
        return out

    def contrasting(self, key: str) -> bool:
        """Whether this forward pass's logits of mask `key` learn by a loss gap
        (`gap_surrogate`, from `contrast_surrogate` or a paired gap)."""
        return (self.relaxed and not bool(self.warming_up)
                and self.gradient[key] in CONTRAST_GRADIENTS)

    def contrast_surrogate(
        self, key: str, loss: torch.Tensor, draws: torch.Tensor, valid: torch.Tensor,
        scale: float,
    ) -> torch.Tensor:
        """A zero-valued term whose gradient on mask `key`'s logits is scale·(mean loss where
        the edge was drawn − mean loss where it was not): ∂loss/∂p, applied to the logit.

        loss `(B, T, rows)` per child and step, draws `(B, T, rows, cols)` the 0/1 masks used,
        valid `(B, T)` the steps that count; scale: the term's weight times the fraction of
        steps it is averaged over, so the gradient is that of the weighted total.
        """
        weight = valid.to(loss.dtype)[..., None, None]
        on, off = draws * weight, (1.0 - draws) * weight
        per_edge = loss.detach().unsqueeze(-1)
        mean_on = (per_edge * on).sum((0, 1)) / on.sum((0, 1)).clamp_min(1.0)
        mean_off = (per_edge * off).sum((0, 1)) / off.sum((0, 1)).clamp_min(1.0)
        both = (on.sum((0, 1)) > 0) & (off.sum((0, 1)) > 0)  # else no contrast to measure
        gap = torch.where(both, mean_on - mean_off, torch.zeros_like(mean_on))
        return self.gap_surrogate(key, gap, scale)

    def gap_surrogate(self, key: str, gap: torch.Tensor, scale: float) -> torch.Tensor:
        """A zero-valued term whose gradient on mask `key`'s logits is scale·gap, gap
        `(rows, cols)` an estimate of ∂loss/∂p per edge (no gradient of its own)."""
        surrogate = scale * (self.logits[key] * gap.detach()).sum()
        return surrogate - surrogate.detach()

    def sparsity(self) -> torch.Tensor:
        """L_sparse = Σ_i w_i ‖C_i‖_1 on the edge probabilities (Eq. A6 / A12); 0 during the
        warm-up. With the contrast gradient its logit gradient is w_i (∂/∂p), not w_i·σ'(l)."""
        total = self.logits[next(iter(self.specs))].new_zeros(())
        if not self.config.learn_masks or bool(self.warming_up):
            return total
        for key, spec in self.specs.items():
            probs = self.probs(key)
            if self.contrasting(key):  # the gradient with respect to p, like the contrast's
                logits = self.logits[key]
                probs = probs.detach() + (logits - logits.detach())
            total = total + spec.weight * probs.sum()
        return total
