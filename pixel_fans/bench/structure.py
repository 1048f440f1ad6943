"""`python -m pixel_fans.bench.structure`: does the trainer's FN-VAE recover the graphs of processes
no recipe was tuned on?

For `--processes` random factored non-stationary MDPs of each `--sizes` (`generated_fnmdp`,
process seeds 0, 1, ...; the change schedule cycles across-episode, within-episode, continuous),
it runs a training run's model initialisation exactly as `python -m pixel_fans.train --task
generated_fnmdp --symbolic` does with `--preset` and the train flags given after `--` (random
episodes, the FN-VAE fitted, the graph fixed), then scores

* the F1 of each learned mask against the truth (C^{θs→s} by the states any θ^s dimension
  touches, `ci_baseline.mask_f1`), beside the F1 of the regression conditional-independence test
  (`bench.ci_baseline`, Proposition 4) on the same random episodes;
* the |Pearson r| of the inferred θ (the θ acting inferred for every initialisation step, as
  stored in replay; best dimension) with each true factor: θ^s (the worst of its dimensions)
  and θ^r;
* the best |r| of an inferred θ^r dimension with the previous reward r_{t-1} (`θr~r-1`): on
  the large processes θ^r has been found to carry the last reward (|r| 0.9) rather than the
  factor (docs/structure.md);
* whether the learned s^min equals the true compact set;

and prints one row per process, then per size and mask the mean and the worst over processes.
The goal (issue 21): mean F1 ≥ 0.9 and worst ≥ 0.8 on s→s, a→s, θ^s→s and s→r.

`--out DIR` also writes DIR/scores.json (every score and the train flags), DIR/report.txt (the
table) and DIR/summary.md (the goal's masks per size, the table the README shows), again after
each process, so a bench stopped part-way keeps what it scored: run with the same `--out` and
train flags, it scores only the processes DIR lacks (a whole table is about two hours on two
cores), and with other `--sizes` or more `--processes` it adds them to the table.
`--rewrite DIR` writes the last two again from scores.json, with no training.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from pixel_fans.bench.ci_baseline import ci_baseline, mask_f1
from pixel_fans.envs.generated import CHANGES, SIZES, WITHIN_INTERVAL, GeneratedFNMDP
from pixel_fans.run.cli import parse_config
from pixel_fans.run.evaluation import pearson, theta_correlations
from pixel_fans.run.loop import Trainer
from pixel_fans.seeding import seed_everything

SCORED_MASKS = ("s->s", "a->s", "theta_s->s", "s->r")
"""The masks of the goal; c^{a→r} (a small action cost) is printed but not scored."""
SHOWN_MASKS = (*SCORED_MASKS, "a->r")
GOAL_MEAN, GOAL_WORST = 0.9, 0.8


@dataclass(frozen=True)
class ProcessScore:
    """What the benchmark measures on one generated process."""

    size: str
    change: str
    process_seed: int
    f1: dict[str, float]
    """FN-VAE F1 per mask in `SHOWN_MASKS`."""
    baseline_f1: dict[str, float]
    """The CI test's F1 per mask on the same episodes."""
    r_theta_s: float
    """|r| of θ^s: the worst over its true dimensions of the best inferred dimension."""
    r_theta_r: float
    r_theta_r_last_reward: float
    """The best |r| of an inferred θ^r dimension with the previous reward r_{t-1} (an episode's
    first step left out): high where θ^r carries the last reward instead of the factor."""
    s_min_exact: bool
    seconds: float


def process_options(size: str, process_seed: int) -> str:
    """`--task-options` of process `process_seed`: its size, and a change kind by the seed."""
    change = CHANGES[process_seed % len(CHANGES)]
    return f"size={size},change={change},process_seed={process_seed}"


def segments(step: np.ndarray, change: str) -> np.ndarray:
    """The CI test's stand-in for θ, per transition `(N, H)`: the episode for across-episode
    change, else the 10-step block of the global step (where θ is constant or nearly so)."""
    n_episodes, horizon = step.shape
    if change == "across_episode":
        return np.repeat(np.arange(n_episodes), horizon).reshape(step.shape)
    return step // WITHIN_INTERVAL


def score_process(size: str, process_seed: int, argv: tuple[str, ...]) -> ProcessScore:
    """Model initialisation on one process, as `train` runs it with `argv`, and its scores."""
    torch.set_num_threads(1)
    options = process_options(size, process_seed)
    with tempfile.TemporaryDirectory(prefix="pixel_fans_structure_") as folder:
        config = parse_config(["--task", "generated_fnmdp", "--task-options", options,
                               "--symbolic", "--method", "fans", "--no-rerun",
                               "--run-dir", folder, "--run.init-threads", "1", *argv])
        seed_everything(config.run.seed)
        trainer = Trainer(config, Path(folder), torch.device("cpu"))
        try:
            start = time.perf_counter()
            trainer.initialise()
            seconds = time.perf_counter() - start
            assert trainer.model is not None
            process = trainer.env.unwrapped
            assert isinstance(process, GeneratedFNMDP)
            graph, truth = trainer.model.graph(), process.true_graph()
            replay, spec = trainer.replay, trainer.spec
            horizon = spec.episode_length + 1  # an episode's slots: its H steps and o_H
            stored = {key: replay.stored(key) for key in ("obs", "action", "reward", "theta_s",
                                                          "theta_r", "theta_true")}
            arrays = {key: value.reshape(-1, horizon, *value.shape[1:])
                      for key, value in stored.items()}
            global_step = np.arange(arrays["obs"].shape[0] * spec.episode_length).reshape(
                -1, spec.episode_length)
            steps = slice(0, spec.episode_length)  # o_H has no action, so no transition out
            found = ci_baseline(arrays["obs"][:, steps], arrays["action"][:, steps],
                                arrays["reward"][:, steps], seed=config.run.seed,
                                segment=segments(global_step, process.change))
            last_reward = best_abs_r(arrays["theta_r"][:, 1:steps.stop],
                                     arrays["reward"][:, : steps.stop - 1])
            inferred = np.concatenate([arrays["theta_s"], arrays["theta_r"]], -1)
            r = theta_correlations(spec, inferred.reshape(-1, inferred.shape[-1]),
                                   arrays["theta_true"].reshape(-1, len(spec.theta_names)))
        finally:
            trainer.close()
    return ProcessScore(
        size, process.change, process_seed,
        {key: mask_f1(key, graph.masks[key].values, truth[key]) for key in SHOWN_MASKS},
        {key: mask_f1(key, found[key], truth[key]) for key in SHOWN_MASKS},
        min(r.get(f"eval/theta_corr/{name}", 0.0) for name in spec.theta_s_names),
        r.get("eval/theta_corr/theta_r", 0.0), last_reward,
        tuple(graph.s_min_indices) == process.true_s_min(), seconds)


def best_abs_r(inferred: np.ndarray, target: np.ndarray) -> float:
    """The largest |Pearson r| of a (varying) column of `inferred` `(..., q)` with `target`
    `(...)`; 0 where nothing varies."""
    columns = inferred.reshape(-1, inferred.shape[-1])
    values = np.asarray(target, np.float64).reshape(-1)
    r = [abs(pearson(column, values)) for column in columns.T]
    finite = [value for value in r if np.isfinite(value)]
    return max(finite, default=0.0)


def report_header(processes: int, argv: tuple[str, ...]) -> list[str]:
    """The report's title and column names."""
    shown = " ".join(argv) or "none"
    return [f"generated_fnmdp: {processes} processes, the trainer's model initialisation "
            f"(train flags: {shown}); F1 FN-VAE / CI test",
            f"{'size':<6}{'change':<16}{'seed':>4}"
            + "".join(f"{key:>12}" for key in SHOWN_MASKS)
            + f"{'|r| θs':>8}{'|r| θr':>8}{'θr~r-1':>8}{'s_min':>7}{'s':>6}"]


def format_row(score: ProcessScore) -> str:
    """One process's row: F1 per mask (FN-VAE / CI test), θ's |r|, s^min, seconds."""
    return (f"{score.size:<6}{score.change:<16}{score.process_seed:>4}"
            + "".join(f"{score.f1[k]:>7.2f}/{score.baseline_f1[k]:.2f}" for k in SHOWN_MASKS)
            + f"{score.r_theta_s:>8.2f}{score.r_theta_r:>8.2f}"
            + f"{score.r_theta_r_last_reward:>8.2f}"
            + f"{'yes' if score.s_min_exact else 'no':>7}{score.seconds:>6.0f}")


def format_summary(scores: list[ProcessScore]) -> list[str]:
    """Per size, the mean and worst of each measure, and whether the goal is met."""
    lines = []
    for size in dict.fromkeys(score.size for score in scores):
        group = [score for score in scores if score.size == size]
        lines.append(f"{size} ({len(group)} processes): mean / worst, FN-VAE | CI test")
        for key in SHOWN_MASKS:
            model = [score.f1[key] for score in group]
            base = [score.baseline_f1[key] for score in group]
            goal = ("" if key not in SCORED_MASKS else
                    "  goal met" if np.mean(model) >= GOAL_MEAN and min(model) >= GOAL_WORST
                    else "  goal not met")
            lines.append(f"  {key:<11} {np.mean(model):.2f} / {min(model):.2f} | "
                         f"{np.mean(base):.2f} / {min(base):.2f}{goal}")
        for name, values in (("|r| θ^s", [s.r_theta_s for s in group]),
                             ("|r| θ^r", [s.r_theta_r for s in group]),
                             ("θ^r ~ r_t-1", [s.r_theta_r_last_reward for s in group])):
            lines.append(f"  {name:<11} {np.mean(values):.2f} / {min(values):.2f}")
        lines.append(f"  s_min exact {sum(s.s_min_exact for s in group)} of {len(group)}")
    return lines


def format_report(scores: list[ProcessScore], argv: tuple[str, ...]) -> str:
    """One row per process, then per size the mean and worst of each measure."""
    return "\n".join([*report_header(len(scores), argv), *map(format_row, scores),
                      *format_summary(scores)])


def format_markdown(scores: list[ProcessScore], argv: tuple[str, ...]) -> str:
    """Per size, the FN-VAE's F1 mean / worst on the goal's masks and the CI test's beside it,
    as a markdown table with its caption."""
    names = {"s->s": "s→s", "a->s": "a→s", "theta_s->s": "θ^s→s", "s->r": "s→r"}
    shown = f"`{' '.join(argv)}`" if argv else "none"
    lines = [f"Structure learning on {len(scores)} generated processes (`python -m "
             f"pixel_fans.bench.structure`, train flags: {shown}): F1 mean / worst of the "
             "FN-VAE (of the CI test on the same episodes):", "",
             "| processes | " + " | ".join(names[key] for key in SCORED_MASKS)
             + " | s^min exact |", "| --- " * (len(SCORED_MASKS) + 2) + "|"]
    for size in dict.fromkeys(score.size for score in scores):
        group = [score for score in scores if score.size == size]
        cells = []
        for key in SCORED_MASKS:
            model = [score.f1[key] for score in group]
            base = [score.baseline_f1[key] for score in group]
            cells.append(f"{np.mean(model):.2f} / {min(model):.2f} "
                         f"({np.mean(base):.2f} / {min(base):.2f})")
        exact = sum(score.s_min_exact for score in group)
        lines.append(f"| {len(group)} {size} | " + " | ".join(cells)
                     + f" | {exact} of {len(group)} |")
    return "\n".join(lines) + "\n"


def table_order(score: ProcessScore) -> tuple[int, int]:
    """Where a process's row goes: by size (small first), then process seed."""
    return list(SIZES).index(score.size), score.process_seed


def read_scores(out: Path) -> tuple[tuple[str, ...], list[ProcessScore]]:
    """The train flags and the scores of `out`/scores.json."""
    saved = json.loads((out / "scores.json").read_text())
    return tuple(saved["train_flags"]), [ProcessScore(**score) for score in saved["scores"]]


def write_results(scores: list[ProcessScore], argv: tuple[str, ...], out: Path) -> None:
    """DIR/scores.json, report.txt and summary.md (see the module docstring), the rows in
    `table_order`."""
    out.mkdir(parents=True, exist_ok=True)
    scores = sorted(scores, key=table_order)
    saved = {"train_flags": list(argv), "scores": [asdict(score) for score in scores]}
    (out / "scores.json").write_text(json.dumps(saved, indent=1) + "\n")
    rewrite_results(out)


def rewrite_results(out: Path) -> None:
    """report.txt and summary.md of `out` from its scores.json."""
    argv, scores = read_scores(out)
    (out / "report.txt").write_text(format_report(scores, argv) + "\n")
    (out / "summary.md").write_text(format_markdown(scores, argv))


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.structure",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--processes", type=int, default=10, help="processes of each size")
    parser.add_argument("--sizes", nargs="+", choices=sorted(SIZES), default=["small", "large"])
    parser.add_argument("--workers", type=int, default=2, help="processes scored at a time")
    parser.add_argument("--out", type=Path, help="write scores.json, report.txt, summary.md here")
    parser.add_argument("--rewrite", type=Path, metavar="DIR",
                        help="only write DIR's report.txt and summary.md from its scores.json")
    parser.add_argument("train", nargs="*",
                        help="flags of every run, after -- (e.g. --preset paper --seed 1)")
    args = parser.parse_args(argv)
    if args.rewrite is not None:
        if not (args.rewrite / "scores.json").is_file():
            parser.error(f"--rewrite {args.rewrite}: no scores.json there; give a folder "
                         "that --out wrote")
        rewrite_results(args.rewrite)
        return (args.rewrite / "report.txt").read_text()
    flags = tuple(args.train)
    scores: list[ProcessScore] = []
    if args.out is not None and (args.out / "scores.json").is_file():
        kept_flags, scores = read_scores(args.out)
        if kept_flags != flags:
            parser.error(f"--out {args.out} holds scores made with the train flags "
                         f"'{' '.join(kept_flags)}'; give those flags to go on with it, or "
                         "another --out")
    done = {(score.size, score.process_seed) for score in scores}
    jobs = [(size, seed) for size in args.sizes for seed in range(args.processes)
            if (size, seed) not in done]
    print("\n".join(report_header(len(scores) + len(jobs), flags)), flush=True)
    for score in sorted(scores, key=table_order):
        print(format_row(score), flush=True)
    with ProcessPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        # each row as soon as it and those before it are scored: a long bench shows its progress
        for score in pool.map(score_process, *zip(*jobs, strict=True), [flags] * len(jobs)):
            scores.append(score)
            print(format_row(score), flush=True)
            if args.out is not None:
                write_results(scores, flags, args.out)
    scores.sort(key=table_order)
    print("\n".join(format_summary(scores)), flush=True)
    return format_report(scores, flags)


if __name__ == "__main__":
    main()
