"""`python -m pixel_fans.bench.theta_use`: how much a trained policy reads its θ inputs.

For each FANS-RL or Oracle run (a run directory, or those inside a folder such as the `--out` of
`pixel_fans.bench.learning`), the newest checkpoint's critic and actor are evaluated on
`--samples` transitions drawn from its replay twice: with the θ each step was stored with, and
with the θ columns of the inputs shuffled across the batch (each state paired with the θ of
another step). It prints
the spread of Q over the batch (min of the twin critics), the mean |ΔQ| the shuffle causes, and
the mean |Δ| of the actor's Gaussian mean (before the tanh). A θ the critic ignores gives |ΔQ|
near 0; on the wind check the Oracle's Q moves by most of its spread. SAC runs have no θ input
and are skipped in a folder, refused when named.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pixel_fans.bench.factor_response import runs_named_or_inside, runs_parser
from pixel_fans.run.checkpoint import NoCheckpoint
from pixel_fans.run.loop import restore_trainer
from pixel_fans.run.restore import RunDirError, load_config

THETA_METHODS = ("fans", "oracle")


@dataclass(frozen=True)
class ThetaUse:
    """One run's answer (Q in return units, the actor's mean in pre-tanh units)."""

    run: str
    method: str
    theta_inputs: int
    """Policy input columns that hold θ (FANS-RL: θ^min; the Oracle: the true θ)."""
    q_std: float
    """Standard deviation of Q over the batch."""
    q_shift: float
    """Mean |Q(s, θ, a) − Q(s, θ', a)| with θ' another step's θ."""
    action_shift: float
    """Mean |μ(s, θ) − μ(s, θ')| over action dimensions."""


def theta_use(run_dir: Path, samples: int, seed: int) -> ThetaUse:
    method = load_config(run_dir).method
    if method not in THETA_METHODS:  # refused before the whole run is rebuilt
        raise RunDirError(f"{run_dir} is a {method} run, whose policy has no θ input; pass "
                          "fans or oracle runs")
    trainer, _ = restore_trainer(run_dir, device="cpu")
    try:
        assert trainer.agent.inputs is not None and trainer.agent.sac is not None
        rng = np.random.default_rng(seed)
        batch = trainer.replay.sample_transitions(samples, rng)
        state = batch["latent_state" if trainer.spec.pixels else "obs"]
        inputs = torch.as_tensor(trainer.agent.inputs(state, batch.get("theta_s"),
                                                      batch.get("theta_r"), batch["theta_true"]))
        first_theta = len(trainer.agent.inputs.state_index)
        order = rng.permutation(samples)

        def shuffled(inputs: torch.Tensor) -> torch.Tensor:
            out = inputs.clone()
            out[:, first_theta:] = inputs[order, first_theta:]
            return out

        action = torch.as_tensor(batch["action"]).float()
        with torch.no_grad():
            q = torch.min(*trainer.agent.sac.critic(inputs, action))
            q_other = torch.min(*trainer.agent.sac.critic(shuffled(inputs), action))
            mean = trainer.agent.sac.actor(inputs)[0]
            mean_other = trainer.agent.sac.actor(shuffled(inputs))[0]
        return ThetaUse(run_dir.name, method, inputs.shape[1] - first_theta, float(q.std()),
                        float((q - q_other).abs().mean()),
                        float((mean - mean_other).abs().mean()))
    finally:
        trainer.close()


def main(argv: list[str] | None = None) -> int:
    parser = runs_parser("pixel_fans.bench.theta_use", __doc__,
                         "FANS-RL or Oracle run directories, or folders of them (their SAC "
                         "runs are skipped)")
    parser.add_argument("--samples", type=int, default=4096,
                        help="replay transitions to evaluate (drawn with replacement)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draw and the shuffle")
    args = parser.parse_args(argv)
    if args.samples < 2:
        parser.error("--samples must be >= 2 (a shuffle needs two steps)")
    try:
        runs = runs_named_or_inside(args.runs, THETA_METHODS)
        if not runs:
            raise RunDirError(f"no FANS-RL or Oracle run in {' '.join(map(str, args.runs))}")
        results = [theta_use(run, args.samples, args.seed) for run in runs]
    except (RunDirError, NoCheckpoint) as error:
        print(f"pixel_fans.bench.theta_use: error: {error}", file=sys.stderr)
        return 2
    print(f"{'run':40} {'method':6} {'θ cols':>6} {'Q std':>7} {'|ΔQ| θ shuffled':>15} "
          f"{'|Δμ| actor':>10}")
    for r in results:
        print(f"{r.run:40} {r.method:6} {r.theta_inputs:6d} {r.q_std:7.2f} {r.q_shift:15.2f} "
              f"{r.action_shift:10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
