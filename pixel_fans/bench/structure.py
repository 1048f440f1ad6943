"""`python -m pixel_fans.bench.structure`: does the FN-VAE recover the true graph and θ?

Trains the symbolic FN-VAE world model alone (no policy learning) on random-policy episodes of
`synthetic_fnmdp`, whose true masks are known, on the CPU within `--minutes`, then prints

* the F1 of each learned binary mask against the truth, beside the F1 of the regression-based
  conditional-independence baseline (`bench.ci_baseline`, Proposition 4) on the same data;
* |Pearson r| between the inferred θ^s, θ^r (the filtered posterior mean at the last step of
  each episode, i.e. that episode's segment posterior) and the true factors, best latent dim;
* whether the learned s^min equals the true compact set.

Training recipe: tiny sizes widened to 64 hidden units, Adam with the model's parameter groups,
batches of 32 sequences that each span `EPISODES_PER_SEQUENCE` consecutive episodes (so θ's
change across an episode boundary is inside the sequence); the networks first fit for
`--mask-warmup` updates under the dense initial masks, then the graph is learned with the L1
weight k4 = `--sparsity-weight` while the mask temperature anneals over 1000 updates, and it is
read after `--updates` (1800: 200 updates at the final temperature). Training sequences keep
`--window` steps on each side of the boundary (the LSTM over 50 steps instead of 100);
evaluation reads whole episodes. The CI baseline runs before training, outside its budget.

What the recipe's choices are measured against (seed 0; `pixel_fans.model.masks` says why):
D.4's k4 = 0.1 keeps the edges from proxies of a parent (dims that carry θ or a parent's own
information; C^{s→s} F1 0.58 with a warm-up, 0.56 without); k4 = 1.0 without a warm-up prunes
true edges before the networks use them (C^{θs→s}, c^{s→r} F1 0). A 300-update warm-up, with θ
not yet well inferred when the graph starts to learn, let s2 (which carries θ^s) replace θ^s and
s1 as parents of s0 (C^{s→s} 0.89, C^{θs→s} 0.80, at 1500 and at 2290 updates alike); 600 fixes
that. `--mask-gradient contrast` kept proxy edges at k4 = 1.0 (warm-up 300, 1962 updates:
C^{s→s} 0.82, C^{θs→s} 0.75) and lost weak true ones at k4 = 3.0 (C^{a→s} 0.86).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch

from pixel_fans.bench.ci_baseline import ci_baseline, mask_f1
from pixel_fans.envs.registry import make_env
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.envs.synthetic import SyntheticFNMDP
from pixel_fans.model import FNVAE, FNVAEConfig

SCORED_MASKS = ("s->s", "a->s", "theta_s->s", "s->r", "a->r")
EPISODES_PER_SEQUENCE = 2
BATCH_SIZE = 32
GOAL_F1, GOAL_R = 0.9, 0.8


@dataclass(frozen=True)
class Episodes:
    """Random-policy data: obs `(N, H, d)`, action `(N, H, m)`, reward `(N, H)`, the true
    θ^s `(N, p)` and θ^r `(N, 1)` per episode, and the env's truth."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    theta_s: np.ndarray
    theta_r: np.ndarray
    true_graph: dict[str, np.ndarray]
    true_s_min: tuple[int, ...]
    spec: EnvSpec


def collect(episodes: int, seed: int, episode_length: int = 50) -> Episodes:
    """`episodes` consecutive episodes (θ follows its across-episode sine) of uniform actions."""
    env, spec = make_env("synthetic_fnmdp", seed=seed, episode_length=episode_length)
    rng = np.random.default_rng(seed)
    h, d, m = spec.episode_length, spec.state_dim, spec.action_dim
    obs = np.zeros((episodes, h, d), np.float32)
    action = rng.uniform(-1.0, 1.0, (episodes, h, m)).astype(np.float32)
    reward = np.zeros((episodes, h), np.float32)
    theta_s = np.zeros((episodes, len(spec.theta_s_names)))
    theta_r = np.zeros((episodes, 1))
    for i in range(episodes):
        o, info = env.reset()
        theta_s[i] = [info["theta"][n] for n in spec.theta_s_names]
        theta_r[i] = info["theta"]["theta_r"]
        for t in range(h):
            obs[i, t] = o
            o, r, _, _, _ = env.step(action[i, t])
            reward[i, t] = r
    process = env.unwrapped
    assert isinstance(process, SyntheticFNMDP)
    truth, s_min = process.true_graph(), process.true_s_min()
    env.close()
    return Episodes(obs, action, reward, theta_s, theta_r, truth, s_min, spec)


def sequences(
    data: Episodes, starts: np.ndarray, window: int | None = None
) -> dict[str, torch.Tensor]:
    """A batch of `EPISODES_PER_SEQUENCE` episodes back to back from each start index.

    window: keep only the last `window` steps of the first episode and the first `window` of
    each later one (None: whole episodes). The boundary, where θ changes, stays inside the
    sequence while the LSTM runs over fewer steps: training is about H / window times faster.
    """
    h = data.obs.shape[1]
    w = h if window is None else min(window, h)
    cuts = [slice(h - w, h)] + [slice(0, w)] * (EPISODES_PER_SEQUENCE - 1)
    picks = [(starts + k, cut) for k, cut in enumerate(cuts)]

    def join(x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.concatenate([x[p][:, cut] for p, cut in picks], 1))

    first = np.zeros((len(starts), w * EPISODES_PER_SEQUENCE), bool)
    first[:, ::w] = True
    return {
        "obs": join(data.obs),
        "action": join(data.action),
        "reward": join(data.reward),
        "is_first": torch.from_numpy(first),
        "change_point": torch.from_numpy(first.copy()),
    }


def train_model(
    data: Episodes, updates: int, minutes: float, seed: int, window: int | None = None,
    log: bool = True, **overrides: object,
) -> tuple[FNVAE, int, float]:
    """Train until `updates` or `minutes` run out; returns the model, updates done, seconds.

    overrides: FNVAEConfig fields on top of the recipe (e.g. mask_learning_rate)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed + 1)
    recipe = dict(inference_hidden=64, lstm_hidden=64, cf_dynamics_hidden=32, dynamics_hidden=32,
                  decoder_hidden=64, mask_anneal_steps=1000, k_sparse=1.0, mask_warmup_steps=600)
    config = FNVAEConfig.tiny(**{**recipe, **overrides})
    model = FNVAE(data.spec, config)
    n_starts = len(data.obs) - EPISODES_PER_SEQUENCE + 1
    model.fit_normalization(sequences(data, np.arange(n_starts)))
    optimiser = torch.optim.Adam(model.param_groups())
    start, done = time.monotonic(), 0
    while done < updates and time.monotonic() - start < 60.0 * minutes:
        model.anneal(done)
        out = model.loss(sequences(data, rng.integers(0, n_starts, BATCH_SIZE), window))
        optimiser.zero_grad()
        out.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
        optimiser.step()
        done += 1
        if log and done % 100 == 0:
            print(f"update {done}: loss {out.total.item():.3f} "
                  f"({time.monotonic() - start:.0f} s)", file=sys.stderr, flush=True)
    return model, done, time.monotonic() - start


def best_abs_corr(inferred: np.ndarray, true: np.ndarray) -> float:
    """max over inferred dims j of |Pearson r(inferred[:, j], true)|: `(N, k)`, `(N,)`."""
    values = [abs(np.corrcoef(inferred[:, j], true)[0, 1]) for j in range(inferred.shape[1])]
    return float(np.nan_to_num(max(values)))


@dataclass(frozen=True)
class ModelScores:
    """What the benchmark measures of a trained model."""

    f1: dict[str, float]
    """F1 of each binary mask in SCORED_MASKS against the truth."""
    r_theta_s: float
    """|r| of θ^s (best inferred dim; the worst over true θ^s dims)."""
    r_theta_r: float
    """|r| of θ^r (best inferred dim)."""
    s_min: tuple[int, ...]
    """The learned compact state set."""


def evaluate_model(model: FNVAE, data: Episodes) -> ModelScores:
    """Mask F1s, θ correlations (segment posterior at each episode's last step), s^min match."""
    h = data.obs.shape[1]
    starts = np.arange(len(data.obs) - EPISODES_PER_SEQUENCE + 1)
    model.eval()
    with torch.no_grad():
        out, _ = model.observe(sequences(data, starts))
    model.train()
    theta_s = out.factors.theta_s_mean[:, h - 1].numpy()
    theta_r = out.factors.theta_r_mean[:, h - 1].numpy()
    graph = model.graph()
    return ModelScores(
        f1={k: mask_f1(k, graph.masks[k].values, data.true_graph[k]) for k in SCORED_MASKS},
        r_theta_s=min(best_abs_corr(theta_s, data.theta_s[starts, j])
                      for j in range(data.theta_s.shape[1])),
        r_theta_r=best_abs_corr(theta_r, data.theta_r[starts, 0]),
        s_min=tuple(int(k) for k in graph.s_min_indices),
    )


def format_report(
    result: ModelScores, baseline_f1: dict[str, float], data: Episodes,
    updates: int, seconds: float, baseline_seconds: float,
) -> str:
    """The printed table: one row per mask (model F1, baseline F1, goal), then θ and s^min."""
    f1 = result.f1
    n, h = data.obs.shape[:2]
    lines = [
        f"synthetic_fnmdp: {n} episodes x {h} steps, random policy; FN-VAE {updates} updates "
        f"in {seconds:.0f} s; CI baseline {baseline_seconds:.1f} s",
        f"{'mask':<14}{'FN-VAE F1':>10}{'CI-test F1':>12}{'goal':>8}",
    ]
    for key in SCORED_MASKS:
        goal = "" if key == "a->r" else f">={GOAL_F1}"
        lines.append(f"{key:<14}{f1[key]:>10.2f}{baseline_f1[key]:>12.2f}{goal:>8}")
    lines.append(f"{'|r| theta_s':<14}{result.r_theta_s:>10.2f}{'-':>12}{f'>={GOAL_R}':>8}")
    lines.append(f"{'|r| theta_r':<14}{result.r_theta_r:>10.2f}{'-':>12}{f'>={GOAL_R}':>8}")
    s_min = result.s_min
    lines.append(f"s_min learned {list(s_min)} true {list(data.true_s_min)} "
                 f"equal: {s_min == data.true_s_min}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=9.0,
                        help="training budget (data and the CI baseline take ~30 s more)")
    parser.add_argument("--updates", type=int, default=1800,
                        help="at most this many updates (warm-up 600 + anneal 1000 + 200 at the "
                             "final temperature)")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--episode-length", type=int, default=50)
    parser.add_argument("--window", type=int, default=25,
                        help="steps kept on each side of the episode boundary in training")
    parser.add_argument("--mask-lr", type=float, default=1e-2, help="Adam lr of mask logits")
    parser.add_argument("--mask-init", type=float, default=3.0, help="initial mask logit")
    parser.add_argument("--sparsity-weight", type=float, default=1.0,
                        help="k4, the weight of the masks' L1 term (D.4: 0.1)")
    parser.add_argument("--mask-warmup", type=int, default=600,
                        help="updates under the dense initial masks before the graph is learned")
    parser.add_argument("--mask-gradient", default="straight_through",
                        choices=("straight_through", "contrast", "relaxed"),
                        help="how mask logits learn (FNVAEConfig.mask_gradient)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    data = collect(args.episodes, args.seed, args.episode_length)
    t0 = time.monotonic()
    baseline = ci_baseline(data.obs, data.action, data.reward, seed=args.seed)
    baseline_seconds = time.monotonic() - t0
    baseline_f1 = {k: mask_f1(k, baseline[k], data.true_graph[k]) for k in SCORED_MASKS}
    model, updates, seconds = train_model(data, args.updates, args.minutes, args.seed, args.window,
                                         mask_learning_rate=args.mask_lr,
                                         mask_init_logit=args.mask_init,
                                         k_sparse=args.sparsity_weight,
                                         mask_warmup_steps=args.mask_warmup,
                                         mask_gradient=args.mask_gradient)
    report = format_report(evaluate_model(model, data), baseline_f1, data, updates, seconds,
                           baseline_seconds)
    print(report, flush=True)
    return report


if __name__ == "__main__":
    main()
