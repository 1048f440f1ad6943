"""`python -m pixel_fans.bench.edge_price`: whether the true θ^s factors' effect on each state
could pay for an edge of C^{θs→s}.

For each symbolic FANS-RL run (a run directory, or those inside a folder such as the `--out` of
`pixel_fans.bench.learning`), the newest checkpoint's state dynamics, under its binary masks and
the θ^s each step acted with, predict every transition its replay holds. The share R² of each
state's residual (in the model's normalised units) that the true θ^s factors explain, fitted by
least squares on the factors of the transition's two steps and their squares, is at most what an
edge from a θ^s that knew the factors could buy per step in the Gaussian likelihood:
−½ log(1 − R²) nats. (The fit is linear and quadratic in each factor, so a factor that acts
otherwise, such as the index of a disabled joint, is underrated.)

An edge pays k4·w3 per update in the loss (`GraphMasks.sparsity`), against the likelihood terms
weighted k1 that read the dynamics masks: `rec_dyn`, and `rec_dyn_mates` with segment mates,
each a per-step mean. It breaks even at a gain of k4·w3 / (k1·n) nats per step, n those terms;
the inferred θ^s, the KL it pays and the inference's own error take more. A state whose best
gain is under the break-even is pruned by the price, whatever θ^s infers.

The true factors serve this diagnosis only; the model never reads them.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pixel_fans.bench.factor_response import runs_named_or_inside, runs_parser
from pixel_fans.model.config import FNVAEConfig
from pixel_fans.run.checkpoint import NoCheckpoint
from pixel_fans.run.config import observes_pixels
from pixel_fans.run.loop import restore_trainer
from pixel_fans.run.restore import RunDirError, load_config

CHUNK = 4096
"""Transitions per forward pass of the dynamics."""


@dataclass(frozen=True)
class StatePrice:
    """One state dimension of one run."""

    name: str
    edge_probability: float
    """The largest probability of an edge into it from a θ^s dimension."""
    residual_rms: float
    """Root mean square of the dynamics' residual, in normalised units."""
    r_squared: float
    """Share of the residual's variance the true θ^s factors explain (least squares)."""

    @property
    def best_gain(self) -> float:
        """Nats per step an exact θ^s edge could buy at most: −½ log(1 − R²)."""
        return -0.5 * float(np.log1p(-min(self.r_squared, 1.0 - 1e-12)))


@dataclass(frozen=True)
class EdgePrice:
    """One run's answer."""

    run: str
    checkpoint: str
    break_even: float
    """Nats per step an edge must buy to pay its L1 price: k4·w3 / (k1·n)."""
    states: tuple[StatePrice, ...]


def break_even(config: FNVAEConfig) -> float:
    """k4·w3 / (k1·n): n is 2 with segment mates (`rec_dyn` and `rec_dyn_mates` read the
    dynamics masks), else 1."""
    terms = 2 if config.segment_mates > 0 else 1
    return config.k_sparse * config.w_theta_s_s / (config.k_rec * terms)


def explained_share(residual: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """R² per column of `residual` `(n, d)` of a least-squares fit on `factors` `(n, f)`, their
    squares and a constant; a column without spread gives 0."""
    features = np.concatenate([np.ones((len(factors), 1)), factors, factors ** 2], axis=1)
    coefficients, *_ = np.linalg.lstsq(features, residual, rcond=None)
    left = residual - features @ coefficients
    total = ((residual - residual.mean(0)) ** 2).sum(0)
    return np.where(total > 0, 1.0 - (left ** 2).sum(0) / np.maximum(total, 1e-300), 0.0)


def edge_price(run_dir: Path) -> EdgePrice:
    config = load_config(run_dir)
    if config.method != "fans":  # refused before the whole run is rebuilt
        raise RunDirError(f"{run_dir} is a {config.method} run without a FANS-RL model; pass "
                          "fans runs")
    if observes_pixels(config.env):
        raise RunDirError(f"{run_dir} is a pixel run, whose states are inferred: pass "
                          "symbolic runs")
    trainer, checkpoint = restore_trainer(run_dir, device="cpu")
    try:
        spec, model, replay = trainer.spec, trainer.agent.model, trainer.replay
        assert model is not None
        if not spec.theta_s_names:
            raise RunDirError(f"{run_dir}: {spec.task} has no true θ^s factor to price")
        step = replay.stored("step")
        target = np.flatnonzero(step[1:] == step[:-1] + 1) + 1  # slots with their step before
        true_s = replay.stored("theta_true")[:, :len(spec.theta_s_names)]
        model.eval()
        with torch.no_grad():
            states = model.encode(torch.as_tensor(replay.stored("obs")).float())
            actions = torch.as_tensor(replay.stored("action")).float()
            theta_s = torch.as_tensor(replay.stored("theta_s")).float()
            residual = np.concatenate([  # in chunks: each child's network sees every row
                (states[rows] - model.transition(states[rows - 1], actions[rows - 1],
                                                 theta_s[rows])[0]).numpy()
                for rows in np.array_split(target, max(len(target) // CHUNK, 1))
            ]).astype(np.float64)
            edges = model.masks.probs("theta_s_to_s").max(-1).values.numpy()
        shares = explained_share(residual, np.concatenate(
            [true_s[target - 1], true_s[target]], axis=1).astype(np.float64))
        rms = np.sqrt((residual ** 2).mean(0))
        return EdgePrice(run_dir.name, checkpoint.name, break_even(model.config), tuple(
            StatePrice(name, float(p), float(r), float(share))
            for name, p, r, share in zip(spec.state_names, edges, rms, shares, strict=True)))
    finally:
        trainer.close()


def main(argv: list[str] | None = None) -> int:
    parser = runs_parser("pixel_fans.bench.edge_price", __doc__,
                         "symbolic FANS-RL run directories, or folders of them (their other "
                         "runs are skipped)")
    parser.add_argument("--top", type=int, default=10,
                        help="states shown per run, by best gain (0: all)")
    args = parser.parse_args(argv)
    if args.top < 0:
        parser.error("--top must be >= 0")
    try:
        runs = runs_named_or_inside(args.runs, ("fans",))
        if not runs:
            raise RunDirError(f"no FANS-RL run in {' '.join(map(str, args.runs))}")
        results = [edge_price(run) for run in runs]
    except (RunDirError, NoCheckpoint) as error:
        print(f"pixel_fans.bench.edge_price: error: {error}", file=sys.stderr)
        return 2
    for result in results:
        print(f"{result.run} ({result.checkpoint}): an edge of C^{{θs→s}} breaks even at "
              f"{result.break_even:.4f} nats per step")
        print(f"  {'state':12} {'edge p':>6} {'residual':>8} {'R² true θ^s':>11} "
              f"{'best gain':>9}  pays at best")
        ranked = sorted(result.states, key=lambda s: s.best_gain, reverse=True)
        for state in ranked[:args.top or None]:
            pays = "yes" if state.best_gain > result.break_even else "no"
            print(f"  {state.name:12} {state.edge_probability:6.2f} {state.residual_rms:8.3f} "
                  f"{state.r_squared:11.3f} {state.best_gain:9.4f}  {pays}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
