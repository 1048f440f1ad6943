"""`python -m pixel_fans.bench.replay_theta`: what θ a FANS-RL policy trained on.

For each FANS-RL run (a run directory, or every FANS-RL run in a folder such as the `--out` of
`pixel_fans.bench.learning`), the newest checkpoint's replay holds the θ^s and θ^r inferred
when each step was taken (Alg. A2 stores them; the SAC updates read them back). The script
splits the replay, oldest first, into `--bins` equal slices and prints, per slice, the Pearson r
of each inferred θ dimension with each true factor. `eval/theta_corr` scores the newest model
on a few evaluation episodes; this scores what the policy learned from, and says which of θ^s
and θ^r carries a factor and whether its meaning drifted while the FN-VAE trained on.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pixel_fans.bench.factor_response import run_dirs, runs_parser
from pixel_fans.run.checkpoint import NoCheckpoint
from pixel_fans.run.evaluation import pearson
from pixel_fans.run.loop import restore_trainer
from pixel_fans.run.restore import RunDirError, load_config


def replay_correlations(run_dir: Path, bins: int) -> dict[tuple[str, str], list[float]]:
    """`{(inferred dimension, true factor): [r per slice, oldest first]}` for a FANS-RL run;
    dimensions are named theta_s0, theta_r0, ..., as in graph.json (nan: a constant slice)."""
    method = load_config(run_dir).method
    if method != "fans":  # refused before the whole run is rebuilt
        raise RunDirError(f"{run_dir} is a {method} run: only FANS-RL infers θ; pass fans runs")
    trainer, _ = restore_trainer(run_dir, device="cpu")
    try:
        truths = trainer.replay.stored("theta_true")
        if len(truths) < 2 * bins:
            raise RunDirError(f"{run_dir}'s replay holds {len(truths)} steps, too few for "
                              f"{bins} slices; lower --bins")
        inferred = {f"{key}{i}": column for key in ("theta_s", "theta_r")
                    for i, column in enumerate(trainer.replay.stored(key).T)}
        slices = np.array_split(np.arange(len(truths)), bins)
        result = {}
        for name, column in inferred.items():
            for index, factor in enumerate(trainer.spec.theta_names):
                result[(name, factor)] = [pearson(column[s], truths[s, index]) for s in slices]
        return result
    finally:
        trainer.close()


def main(argv: list[str] | None = None) -> int:
    parser = runs_parser("pixel_fans.bench.replay_theta", __doc__,
                         "FANS-RL run directories, or folders of them (their other runs are "
                         "skipped)")
    parser.add_argument("--bins", type=int, default=5, help="slices of the replay, oldest first")
    args = parser.parse_args(argv)
    if args.bins < 1:
        parser.error("--bins must be >= 1")
    lines = [f"Pearson r of the replay's inferred θ with the true factor, {args.bins} slices "
             "oldest → newest"]
    try:
        runs = [run for run in run_dirs(args.runs) if load_config(run).method == "fans"]
        if not runs:
            raise RunDirError(f"no FANS-RL run in {' '.join(map(str, args.runs))}: only "
                              "FANS-RL infers θ")
        for run in runs:
            for (name, factor), rs in replay_correlations(run, args.bins).items():
                lines.append(f"{run.name:40} {name:>9} ~ {factor:14} "
                             + " ".join(f"{r:+6.2f}" for r in rs))
    except (RunDirError, NoCheckpoint) as error:
        print(f"pixel_fans.bench.replay_theta: error: {error}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
