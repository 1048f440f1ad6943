"""FN-VAE configuration (frozen, typed; defaults from appendix D.4) and the resolved sizes.

`FNVAEConfig` holds what a user chooses, the θ sizes included (the model never reads how many
true factors a task has); `ModelDims` holds what the env decides (pixels or not, state and action
sizes) beside them, resolved once from an `EnvSpec` by `resolve_dims` so that the config is
never mutated (config is frozen once parsed).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal, get_args

from pixel_fans.envs.spec import EnvSpec

Smoothness = Literal["plain", "ma", "ema"]
MaskGradient = Literal[
    "straight_through", "leave_one_out", "contrast", "paired_contrast", "relaxed"
]
ThetaPosterior = Literal["segment", "step"]
SMOOTHNESS_KINDS: tuple[str, ...] = get_args(Smoothness)
MASK_GRADIENTS: tuple[str, ...] = get_args(MaskGradient)
THETA_POSTERIORS: tuple[str, ...] = get_args(ThetaPosterior)


@dataclass(frozen=True)
class FNVAEConfig:
    """Sizes, loss weights and mask settings of the FN-VAE (D.4 unless a docstring says why)."""

    latent_dim: int = 40
    """Latent state features in pixel mode (D.4: 40); symbolic mode uses the state dimension."""
    theta_s_dim: int = 20
    """Size of θ^s, chosen by the user, never read from the env: D.4 gives 40 latent change
    factors on Half-Cheetah and Minitaur (20 on Sawyer), split here evenly between θ^s and θ^r;
    C^{θs→s}, C^{θs→θs} and θ^min decide which dimensions matter."""
    theta_r_dim: int = 20
    """Size of θ^r (see `theta_s_dim`); every θ^r dimension reaches the reward (B.3)."""
    cnn_filters: tuple[int, ...] = (32, 64, 128, 256, 256)
    """Filters of the 5 conv layers (D.4)."""
    cnn_kernels: tuple[int, ...] = (5, 3, 3, 3, 4)
    """Kernel sizes of the 5 conv layers (D.4)."""
    inference_hidden: int = 256
    """Width of the 2-layer MLP before each inference LSTM (CF and state inference, D.4)."""
    lstm_hidden: int = 256
    """Hidden units of each inference LSTM (D.4: 256)."""
    cf_dynamics_hidden: int = 512
    """Width of the 2-layer CF dynamics networks p_γ^s, p_γ^r, one per θ dimension (D.4: 512)."""
    dynamics_hidden: int = 256
    """Width of the 2-layer factored state dynamics, per state dimension (D.4's 512 is one net;
    at 128 a θ^s dimension also reached a child it does not drive, making up for that child
    network's misfit: docs/paper_map.md, departure 4)."""
    decoder_hidden: int = 512
    """Width of the 2-layer reward decoders and one-step predictors (D.4: 512)."""
    mixed_theta_encoder: bool = False
    """One CF inference network for θ^s and θ^r together (the C.5 ablation)."""
    theta_posterior: ThetaPosterior = "segment"
    """`segment`: one θ per change segment, the filtered posterior at its last step (Alg. A2);
    `step`: every step decodes with its own filtered θ."""
    segment_mates: int = 16
    """Steps per training window whose rewards and transitions are also decoded with a held θ of
    the window: each is drawn from the change segment of a step of the window picked at random
    (before, inside or after the window) and decoded with that segment's θ. A θ that must
    explain its whole segment cannot be a summary of the window's own rewards.
    Symbolic only (a pixel state is inferred from its history, so a lone step has none; pixel
    models train without mates); 0 (the paper) decodes the window alone. 16: part of the
    structure recipe (docs/structure.md), θ^r's |r| with its factor 0.85 / 0.82 on generated
    processes against at most 0.63 / 0.15 without."""
    mate_radius: int = 5
    """Where a segment is one step (continuous change), its mates are the steps within this
    many of it in the same episode, over which θ is taken to move little (as the smoothness
    term assumes)."""
    learn_masks: bool = True
    """Learn the causal masks; False fixes every mask to 1 (the 'w/o C' ablation of C.5)."""
    mask_init_logit: float = 3.0
    """Initial mask logit: masks start dense (σ(3) ≈ 0.95) and the L1 term prunes them."""
    mask_threshold: float = 0.5
    """An edge is read as present when σ(logit) > this (binary masks, graph.json, s^min)."""
    mask_gradient: MaskGradient = "leave_one_out"
    """How mask logits learn (see `masks.py`): `leave_one_out` (hard Bernoulli draws with the
    Gumbel-sigmoid relaxation's gradient, each edge's gradient taken only at the steps where the
    child's other present parents were drawn: against `straight_through` on six generated
    processes, s→s higher on all six and C^{θs→s} on four, docs/structure.md),
    `straight_through` (the same without the leave-one-out selection: the paper's masks),
    `contrast` (hard draws; each edge's gradient is the loss with it drawn minus without, over
    the batch's steps) or `relaxed` (soft draws). The reward masks take
    `reward_mask_gradient`."""
    reward_mask_gradient: MaskGradient = "paired_contrast"
    """How the logits of c^{s→r} and c^{a→r} learn (the choices of `mask_gradient`, and
    `paired_contrast`: the contrast with each edge's gap measured with it forced on and off at
    the same steps and draws). A contrast with w4 = w5 = 0.3 is the structure recipe's: under
    `leave_one_out` c^{s→r} keeps a state that predicts a reward parent in place of it (F1 0.00
    on a generated process and on `examples/factored_process.py`, 1.00 with `contrast`); the
    paired gap also prunes the non-parents the unpaired one left on `small` 2 and 9 (c^{s→r}
    0.67 and 0.50 → 1.00; docs/structure.md, session 33)."""
    mask_tau_start: float = 1.0
    """Gumbel-sigmoid temperature at update 0."""
    mask_tau_end: float = 0.2
    """Gumbel-sigmoid temperature after `mask_anneal_steps` updates (linear in between)."""
    mask_anneal_steps: int = 5000
    """Updates over which the temperature is annealed (`FNVAE.anneal(step)`), after the warm-up."""
    mask_warmup_steps: int = 800
    """First updates in which the networks fit under fixed dense masks (no logit gradient, no
    sparsity term) before the graph is learned; 0 (the paper) learns it from the first update.
    800 of a 1,800-update initialisation is the structure recipe (docs/structure.md); the
    presets size it with their initialisation."""
    k_rec: float = 0.8
    """k1: weight of the reconstruction terms (D.4)."""
    k_pred: float = 0.8
    """k2: weight of the one-step prediction terms (D.4)."""
    k_kl: float = 0.05
    """k3: weight of the KL terms but θ^s's (D.4: 0.5). 0.05 is the structure recipe's: a θ^r
    posterior held less tightly to its CF prior follows the factor (docs/structure.md)."""
    k_kl_theta_s: float = 0.5
    """k3 of θ^s's KL, `kl_theta_s`, from the end of the mask warm-up (D.4's 0.5; during the
    warm-up θ^s learns at `k_kl`). At `k_kl`'s 0.05 the information θ is given is priced at a
    sixteenth of the likelihood it buys, and the posterior, which has seen its segment's
    transitions, bought a spare θ^s dimension to explain a state's noise there: C^{θs→s} 0.67
    on `small` 1 and 8, 1.00 with this (docs/structure.md, session 34). At 0.5 from the first
    update θ^s was not found under continuous change (|r| 0.27)."""
    k_kl_policy: float = 0.5
    """k3 of every KL once the graph is fixed (the policy phase; D.4's 0.5). The structure
    recipe's `k_kl` serves the graph search: 0.5 after it raised the cheetah wind check's mean
    evaluation return by 5.0 ± 1.6 over 0.05 (four seeds; docs/learning_check.md, session 39)."""
    k_sparse: float = 0.5
    """k4: weight of the sparsity term (D.4: 0.1). 0.5 after the mask warm-up is the structure
    recipe's, measured over 20 generated processes (docs/structure.md); 0.1 left proxy edges on
    synthetic_fnmdp (docs/measurements.md)."""
    k_smooth: float = 0.02
    """k5: weight of the smoothness term (D.4)."""
    w_s_s: float = 0.1
    """w1: L1 weight of C^{s→s} (D.4)."""
    w_a_s: float = 0.1
    """w2: L1 weight of C^{a→s} (D.4)."""
    w_theta_s_s: float = 0.1
    """w3: L1 weight of C^{θs→s} (D.4)."""
    w_s_r: float = 0.3
    """w4: L1 weight of c^{s→r} (D.4: 0.1). 0.3 with the contrast gradient is the structure
    recipe's: at 0.1 a weak proxy's measured benefit still exceeds its weight
    (docs/structure.md)."""
    w_a_r: float = 0.3
    """w5: L1 weight of c^{a→r} (D.4: 0.1), as w4."""
    w_theta_s_theta_s: float = 0.1
    """w6: L1 weight of C^{θs→θs} (D.4)."""
    w_theta_r_theta_r: float = 0.1
    """w7: L1 weight of C^{θr→θr} (D.4)."""
    w_s_o: float = 0.1
    """w8: L1 weight of c^{s→o}, pixels only (D.4)."""
    smoothness: Smoothness = "plain"
    """Smoothness loss: `plain` (Eq. A7), `ma` or `ema` (C.5)."""
    smooth_window: int = 2
    """Window T of the moving-average smoothness loss (C.5 uses 2)."""
    smooth_beta: float = 0.98
    """β of the exponential-moving-average smoothness loss (C.5 uses 0.98)."""
    pixel_std: float = 1.0
    """Fixed std of the Gaussian pixel likelihood, in [-0.5, 0.5] pixel units."""
    learned_reward_std: bool = True
    """Reward decoders predict their std (bounded); False: the fixed `reward_std`."""
    reward_std: float = 1.0
    """Fixed std of the Gaussian reward likelihood (normalised units) when not learned."""
    kl_free_nats: float = 0.0
    """Free nats per KL term and step (0 = the paper's plain KL)."""
    learning_rate: float = 1e-3
    """Adam learning rate of the networks (D.4's 0.1 is for plain SGD; see docs/paper_map.md,
    departure 2); 1e-3 is the structure recipe's (docs/structure.md), 3e-4 the earlier
    default."""
    mask_learning_rate: float = 1e-2
    """Adam learning rate of the mask logits, so that pruning takes hundreds of updates."""
    grad_clip_norm: float = 100.0
    """Global gradient-norm clip applied by the trainer."""

    def __post_init__(self) -> None:
        if self.smoothness not in SMOOTHNESS_KINDS:
            raise ValueError(f"smoothness must be one of {SMOOTHNESS_KINDS}, got {self.smoothness}")
        if self.theta_posterior not in THETA_POSTERIORS:
            raise ValueError(
                f"theta_posterior must be one of {THETA_POSTERIORS}, got {self.theta_posterior}"
            )
        if len(self.cnn_filters) != len(self.cnn_kernels):
            raise ValueError("cnn_filters and cnn_kernels must have the same length")
        for name in ("mask_gradient", "reward_mask_gradient"):
            if getattr(self, name) not in MASK_GRADIENTS:
                raise ValueError(
                    f"{name} must be one of {MASK_GRADIENTS}, got {getattr(self, name)}"
                )
        if self.mask_gradient == "paired_contrast":
            raise ValueError("mask_gradient='paired_contrast' applies to the reward masks only: "
                             "set reward_mask_gradient to it")
        if not 0.0 < self.mask_threshold < 1.0:
            raise ValueError(f"mask_threshold must lie in (0, 1), got {self.mask_threshold}")
        if self.mask_warmup_steps < 0 or self.mask_anneal_steps < 0:
            raise ValueError("mask_warmup_steps and mask_anneal_steps must be >= 0")
        if self.segment_mates < 0 or self.mate_radius < 0:
            raise ValueError(f"segment_mates and mate_radius must be >= 0, got "
                             f"{self.segment_mates} and {self.mate_radius}")
        if self.latent_dim < 1 or self.smooth_window < 1:
            raise ValueError("latent_dim and smooth_window must be >= 1")
        if self.theta_s_dim < 1 or self.theta_r_dim < 1:
            raise ValueError(f"theta sizes must be >= 1, got theta_s_dim={self.theta_s_dim}, "
                             f"theta_r_dim={self.theta_r_dim}")

    @classmethod
    def tiny(cls, **overrides: object) -> FNVAEConfig:
        """Small sizes for tests and CPU smoke runs (same structure, a few thousand weights),
        the graph learned from the first update (no warm-up; the presets set their own)."""
        small = cls(
            latent_dim=6,
            theta_s_dim=4,
            theta_r_dim=4,
            cnn_filters=(4, 8, 8, 16, 16),
            inference_hidden=32,
            lstm_hidden=32,
            cf_dynamics_hidden=16,
            dynamics_hidden=16,
            decoder_hidden=32,
            mask_anneal_steps=100,
            mask_warmup_steps=0,
        )
        return replace(small, **overrides)  # type: ignore[arg-type]

    def paper(self) -> FNVAEConfig:
        """This config with the appendix's own loss weights and mask training in place of the
        structure recipe (`PAPER_VALUES`; the train flag `--paper-model`)."""
        return replace(self, **PAPER_VALUES)  # type: ignore[arg-type]


PAPER_VALUES: dict[str, object] = {
    "k_sparse": 0.1, "k_kl": 0.5, "mask_warmup_steps": 0, "segment_mates": 0,
    "mask_gradient": "straight_through", "reward_mask_gradient": "straight_through",
    "w_s_r": 0.1, "w_a_r": 0.1, "learning_rate": 3e-4,
}
"""The values the structure recipe departs from, as the appendix has them: D.4's k4 and k3,
the graph learned from the first update with straight-through gradients, no segment mates; the
learning rate is the Adam rate used before the recipe (D.4's 0.1 diverges with Adam, departure
2). They are also what a saved config without these fields was trained with (but one without
`reward_mask_gradient` trained its reward masks by its `mask_gradient`, one without
`k_kl_theta_s` weighted θ^s's KL by its `k_kl`)."""

PRESETS: dict[str, FNVAEConfig] = {"default": FNVAEConfig(), "paper": FNVAEConfig().paper(),
                                   "tiny": FNVAEConfig.tiny()}
"""Named configurations: `default` (the structure recipe), `paper` (D.4 as written) and `tiny`
(tests)."""


@dataclass(frozen=True)
class ModelDims:
    """The model's sizes: what the env decides, resolved from an `EnvSpec`, and the config's θ
    sizes."""

    pixels: bool
    """Stacked frames (True) or the symbolic state (False)."""
    obs_shape: tuple[int, ...]
    """One observation: `(k, H, W, 3)` uint8 or `(d,)` float."""
    state_dim: int
    """d: latent state features (pixels) or the observed state's dimension (symbolic)."""
    action_dim: int
    """m: action dimension."""
    theta_s_dim: int
    """p: size of θ^s."""
    theta_r_dim: int
    """q: size of θ^r."""
    frame_stack: int
    """k: frames per observation (1 in symbolic mode)."""
    image_size: int
    """Square frame side (0 in symbolic mode)."""


def resolve_dims(spec: EnvSpec, config: FNVAEConfig) -> ModelDims:
    """The model's sizes for `spec` under `config`."""
    if spec.pixels:
        expected = (spec.frame_stack, spec.image_size, spec.image_size, 3)
        if tuple(spec.obs_shape) != expected:
            raise ValueError(f"pixel EnvSpec obs_shape {spec.obs_shape}, expected {expected}")
    return ModelDims(
        pixels=spec.pixels,
        obs_shape=tuple(spec.obs_shape),
        state_dim=config.latent_dim if spec.pixels else spec.state_dim,
        action_dim=spec.action_dim,
        theta_s_dim=config.theta_s_dim,
        theta_r_dim=config.theta_r_dim,
        frame_stack=spec.frame_stack if spec.pixels else 1,
        image_size=spec.image_size if spec.pixels else 0,
    )
