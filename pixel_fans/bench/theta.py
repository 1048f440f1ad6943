"""`python -m pixel_fans.bench.theta`: does FANS-RL's inferred θ carry the true change factors?

Runs a training run's model initialisation (Alg. A2 lines 3-6: random episodes, the FN-VAE fitted
on them, the graph fixed) on a symbolic task, exactly as `python -m pixel_fans.train` does it with
the same preset and flags, then reads the θ the fitted model infers for every initialisation step
(what goes into replay, and what the policy would read) and prints, per true factor, the largest
|Pearson r| of an inferred θ dimension with it (`eval/theta_corr`'s measure): over all steps, over
episode means, and at given steps within the episode. Step 0 is the change point of an
across-episode factor, where θ comes from the CF dynamics prior p(θ_m | θ_{m-1}) alone; later
steps add that episode's evidence. A last line per factor gives each θ dimension's own signed r
over all steps, which says whether θ^s or θ^r carries it.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from pixel_fans.run.config import TrainConfig, preset_config, with_values
from pixel_fans.run.evaluation import pearson, theta_correlations
from pixel_fans.run.loop import Trainer
from pixel_fans.seeding import seed_everything

STEPS_IN_EPISODE = (0, 1, 5, 10, 25, 49)


def fitted_theta(config: TrainConfig) -> tuple[dict[str, np.ndarray], Trainer, float]:
    """Model initialisation of `config`; the replay's θ^s, θ^r, true θ and step-in-episode arrays,
    the trainer, and the seconds it took."""
    seed_everything(config.run.seed)  # as `run` does: the networks' initial weights
    trainer = Trainer(config, Path(config.run.run_dir or "."), torch.device("cpu"))
    try:
        start = time.perf_counter()
        trainer.initialise()
        seconds = time.perf_counter() - start
        arrays = {key: value.numpy() for key, value in
                  trainer.replay.state_dict()["arrays"].items()
                  if key in ("theta_s", "theta_r", "theta_true", "step")}
    finally:
        trainer.close()
    return arrays, trainer, seconds


def report(config: TrainConfig, steps: tuple[int, ...]) -> dict[str, dict[str, float]]:
    """Per true factor: `all`, `episodes` and `step <k>` correlations (see the module docstring)."""
    arrays, trainer, seconds = fitted_theta(config)
    spec, model = trainer.spec, trainer.model
    assert model is not None  # method fans
    inferred = np.concatenate([arrays["theta_s"], arrays["theta_r"]], axis=1)
    truths, position = arrays["theta_true"], arrays["step"]
    episode = np.cumsum(position == 0) - 1
    means = [np.stack([values[episode == e].mean(0) for e in range(episode.max() + 1)])
             for values in (inferred, truths)]
    parts = {"all": theta_correlations(spec, inferred, truths),
             "episodes": theta_correlations(spec, *means)}
    for k in steps:
        parts[f"step {k}"] = theta_correlations(spec, inferred[position == k],
                                                truths[position == k])
    names = [f"{key}{i}" for key in ("theta_s", "theta_r") for i in range(arrays[key].shape[1])]
    run = config.run
    print(f"{config.env.task}: {run.init_episodes} random episodes, {run.init_updates} model "
          f"updates on sequences of {run.sequence_length} (batch {run.model_batch}), seed "
          f"{run.seed}: {seconds:.0f} s; θ^min {model.graph().to_json()['theta_min']}")
    table: dict[str, dict[str, float]] = {}
    for name in spec.theta_names:
        key = f"eval/theta_corr/{name}"
        table[name] = {part: values[key] for part, values in parts.items() if key in values}
        shown = "  ".join(f"{part} {value:.2f}" for part, value in table[name].items())
        print(f"  |r| {name}: {shown}")
        truth = truths[:, spec.theta_names.index(name)]
        signed = (f"{dim} {pearson(column, truth):+.2f}"
                  for dim, column in zip(names, inferred.T, strict=True))
        print("      by dimension, all steps: " + "  ".join(signed))
    return table


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.theta", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="half_cheetah_wind_aep", help="symbolic task")
    parser.add_argument("--preset", default="cpu", choices=("debug", "cpu", "paper"),
                        help="the training preset whose initialisation is measured")
    parser.add_argument("--seed", type=int, default=0, help="seed of the run")
    parser.add_argument("--task-options", help="KEY=VALUE[,KEY=VALUE...], as train's")
    parser.add_argument("--init-episodes", type=int, help="random episodes (default: preset's)")
    parser.add_argument("--init-updates", type=int, help="model updates (default: preset's)")
    parser.add_argument("--sequence-length", type=int,
                        help="length of the model's training sequences (default: preset's)")
    parser.add_argument("--model-batch", type=int, help="sequences per batch (default: preset's)")
    parser.add_argument("--model-burn-in", type=int,
                        help="burn-in slots before each training window (default: preset's)")
    parser.add_argument("--steps", type=int, nargs="+", default=list(STEPS_IN_EPISODE),
                        help="steps within the episode to report")
    args = parser.parse_args()
    values = {name: getattr(args, name) for name in (
        "init_episodes", "init_updates", "sequence_length", "model_batch", "model_burn_in")
        if getattr(args, name) is not None}
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="pixel_fans_theta_") as folder:
        values.update(task=args.task, pixels=False, method="fans", seed=args.seed,
                      task_options=args.task_options, no_rerun=True, run_dir=folder)
        report(with_values(preset_config(args.preset), values), tuple(args.steps))


if __name__ == "__main__":
    main()
