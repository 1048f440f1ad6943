"""`python -m pixel_fans.bench.learning`: FANS-RL against SAC and the Oracle on one task.

Trains every method for every seed (each run a `python -m pixel_fans.train` process, `--workers`
at a time, one torch thread each) and prints the mean and standard deviation over seeds of the
final evaluation return, each method's lead over SAC with the standard error of that difference
(whether a gap stands out of the spread between seeds), and (when both run) the score normalised
between SAC (0) and the Oracle (1); then the same for the mean return over every evaluation of a
run (its learning curve's area over its length: how fast a method gets there, not only where it
ends). `--methods fans` with flags after `--` measures a FANS-RL variant alone. Each run keeps
its run dir (metrics, checkpoints, graph) under --out; running the script again resumes a run
dir that holds a checkpoint and reads a finished one, and with a larger --steps trains the
finished runs on (`train --resume --total-steps`).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from math import nan
from pathlib import Path
from typing import TypeVar

from pixel_fans.run.jobs import train_run
from pixel_fans.run.results import final_row

METHODS = ("fans", "sac", "oracle")


def final_return(run_dir: Path) -> float | None:
    """The run's `final/return` (`run.results.final_row`); None while it has not finished."""
    metrics = run_dir / "metrics.jsonl"
    row = final_row(metrics.read_text()) if metrics.exists() else None
    return float(row["final/return"]) if row is not None else None


def mean_eval_return(run_dir: Path) -> float:
    """The mean `eval/return` over the run's evaluations, one per step (a run trained on keeps
    its earlier evaluations)."""
    by_step: dict[int, float] = {}
    for line in (run_dir / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if "eval/return" in row:
            by_step[int(row["step"])] = float(row["eval/return"])
    return statistics.mean(by_step.values())


def learning_run(run_dir: Path, argv: list[str], steps: int, workers: int = 1
                 ) -> tuple[float, bool]:
    """`run.jobs.train_run` of `steps` policy steps into `run_dir` with the train flags `argv`
    (output appended to RUN_DIR.log), one of `workers` at a time, which share the cores: its
    final return, and whether this call trained (False: a finished run was read)."""
    cores = max((os.cpu_count() or 1) // workers, 1)
    trained = train_run(run_dir, argv, steps, run_dir.parent / f"{run_dir.name}.log", cores)
    value = final_return(run_dir)
    assert value is not None  # train_run checked that it finished
    return value, trained


def lead_over(values: list[float], baseline: list[float]) -> tuple[float, float]:
    """mean(values) − mean(baseline) and its standard error, √(s²/n + s_b²/n_b) (independent
    seeds; nan with fewer than two of either)."""
    lead = statistics.mean(values) - statistics.mean(baseline)
    if min(len(values), len(baseline)) < 2:
        return lead, nan
    variance = (statistics.variance(values) / len(values)
                + statistics.variance(baseline) / len(baseline))
    return lead, variance ** 0.5


Job = TypeVar("Job")


def run_jobs(
    jobs: list[Job], train: Callable[[Job], tuple[float, bool]], workers: int, out: str
) -> tuple[dict[Job, float], str]:
    """`train` every job, `workers` at a time: the final returns by job, and a note of the wall
    time (and of how many finished runs were only read)."""
    start = time.perf_counter()
    with ThreadPoolExecutor(workers) as pool:
        futures = {job: pool.submit(train, job) for job in jobs}
        outcomes = {job: future.result() for job, future in futures.items()}
    minutes = (time.perf_counter() - start) / 60
    read = sum(not trained for _, trained in outcomes.values())
    note = f"{minutes:.0f} min on this machine"
    if read:
        note += f" ({read} finished runs read from {out})"
    return {job: value for job, (value, _) in outcomes.items()}, note


def run_dir_of(job: tuple[str, int], args: argparse.Namespace) -> Path:
    method, seed = job
    return Path(args.out) / f"{args.task}-{method}-{seed}"


def method_rows(measure: str, per_seed: dict[str, list[float]]) -> list[str]:
    """A header and a row per method: mean and std over seeds of `measure`, the lead over SAC
    ± its standard error, the score normalised between SAC and the Oracle, every seed's value."""
    means = {m: statistics.mean(values) for m, values in per_seed.items()}
    lines = [f"{'method':8} {measure:>14} {'± std':>8} {'vs sac ± s.e.':>15} "
             f"{'normalised':>11}  per seed"]
    span = means["oracle"] - means["sac"] if {"sac", "oracle"} <= set(means) else 0.0
    for method, values in per_seed.items():
        spread = statistics.stdev(values) if len(values) > 1 else 0.0
        versus = ""
        if method != "sac" and "sac" in per_seed:
            lead, error = lead_over(values, per_seed["sac"])
            versus = f"{lead:+.1f} ± {error:.1f}"
        # + 0.0: SAC's own score over a negative span would print as -0.00
        normalised = (means[method] - means["sac"]) / span + 0.0 if span else nan
        shown = " ".join(f"{v:.1f}" for v in values)
        lines.append(f"{method:8} {means[method]:14.1f} {spread:8.1f} {versus:>15} "
                     f"{normalised:11.2f}  {shown}")
    return lines


def train(job: tuple[str, int], args: argparse.Namespace) -> tuple[float, bool]:
    method, seed = job
    run_dir = run_dir_of(job, args)
    return learning_run(run_dir, [
        "--task", args.task, "--symbolic",
        "--method", method, "--seed", str(seed), "--preset", args.preset,
        "--total-steps", str(args.steps), "--run-dir", str(run_dir), "--no-rerun",
        "--eval-episodes", str(args.eval_episodes), *args.extra], args.steps, args.workers)


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.learning",
                                     description=__doc__)
    parser.add_argument("--task", default="half_cheetah_wind_aep", help="symbolic task")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per method")
    parser.add_argument("--steps", type=int, default=15_000, help="policy steps per run")
    parser.add_argument("--preset", default="cpu", help="preset of every run")
    parser.add_argument("--eval-episodes", type=int, default=10, help="final evaluation size")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                        help="methods to train (default all three)")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time")
    parser.add_argument("--out", default="runs/learning", help="folder of the run dirs")
    parser.add_argument("extra", nargs="*", help="more flags for every run (after --)")
    args = parser.parse_args()

    methods = [method for method in METHODS if method in args.methods]
    # FANS-RL runs first: they take about twice as long, so starting them early ends sooner
    jobs = [(method, seed) for method in methods for seed in range(args.seeds)]
    results, timing = run_jobs(jobs, lambda job: train(job, args), args.workers, args.out)
    per_seed = {m: [results[(m, s)] for s in range(args.seeds)] for m in methods}
    curves = {m: [mean_eval_return(run_dir_of((m, s), args)) for s in range(args.seeds)]
              for m in methods}
    flags = f" {' '.join(args.extra)}," if args.extra else ""
    print(f"{args.task},{flags} {args.seeds} seeds × {args.steps} policy steps "
          f"(preset {args.preset}), {timing}")
    print("\n".join(method_rows("final return", per_seed)))
    print("\n".join(method_rows("mean of evals", curves)))
    summary = {"task": args.task, "steps": args.steps, "seeds": args.seeds,
               "preset": args.preset, "extra": args.extra,
               "results": {f"{m}-{s}": v for (m, s), v in results.items()},
               "mean_eval_returns": {f"{m}-{s}": curves[m][s] for m, s in jobs}}
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
