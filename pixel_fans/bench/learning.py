"""`python -m pixel_fans.bench.learning`: FANS-RL against SAC and the Oracle on one task.

Trains every method for every seed (each run a `python -m pixel_fans.train` process, `--workers`
at a time, one torch thread each) and prints the mean and standard deviation over seeds of the
final evaluation return, and the score normalised between SAC (0) and the Oracle (1). Each run
keeps its run dir (metrics, checkpoints, graph) under --out; running the script again resumes a
run dir that holds a checkpoint and reads a finished one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

METHODS = ("fans", "sac", "oracle")


def final_return(run_dir: Path) -> float | None:
    """The run's `final/return` from its metrics.jsonl; None while it has not finished."""
    metrics = run_dir / "metrics.jsonl"
    lines = metrics.read_text().splitlines() if metrics.exists() else []
    for line in reversed(lines):
        row = json.loads(line)
        if "final/return" in row:
            return float(row["final/return"])
    return None


def train(task: str, method: str, seed: int, args: argparse.Namespace) -> tuple[float, bool]:
    """One run's final return, and whether this call trained (False: read a finished run)."""
    run_dir = Path(args.out) / f"{task}-{method}-{seed}"
    command = [sys.executable, "-m", "pixel_fans.train", "--task", task, "--symbolic",
               "--method", method, "--seed", str(seed), "--preset", args.preset,
               "--total-steps", str(args.steps), "--run-dir", str(run_dir), "--no-rerun",
               "--eval-episodes", str(args.eval_episodes), *args.extra]
    finished = final_return(run_dir)
    if finished is not None:  # a finished run is read, not run again
        return finished, False
    if (run_dir / "checkpoints").is_dir():
        command = [sys.executable, "-m", "pixel_fans.train", "--resume", str(run_dir)]
    log = run_dir.parent / f"{run_dir.name}.log"
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as handle:
        subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, check=True)
    value = final_return(run_dir)
    if value is None:
        raise RuntimeError(f"{run_dir} has no final/return: the run did not finish")
    return value, True


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.learning",
                                     description=__doc__)
    parser.add_argument("--task", default="half_cheetah_wind_aep", help="symbolic task")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per method")
    parser.add_argument("--steps", type=int, default=15_000, help="policy steps per run")
    parser.add_argument("--preset", default="cpu", help="preset of every run")
    parser.add_argument("--eval-episodes", type=int, default=10, help="final evaluation size")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time")
    parser.add_argument("--out", default="runs/learning", help="folder of the run dirs")
    parser.add_argument("extra", nargs="*", help="more flags for every run (after --)")
    args = parser.parse_args()

    jobs = [(method, seed) for seed in range(args.seeds) for method in METHODS]
    start = time.perf_counter()
    with ThreadPoolExecutor(args.workers) as pool:
        futures = {job: pool.submit(train, args.task, *job, args) for job in jobs}
        outcomes = {job: future.result() for job, future in futures.items()}
    minutes = (time.perf_counter() - start) / 60
    results = {job: value for job, (value, _) in outcomes.items()}
    read = sum(not trained for _, trained in outcomes.values())
    means = {m: statistics.mean(results[(m, s)] for s in range(args.seeds)) for m in METHODS}
    print(f"{args.task}, {args.seeds} seeds × {args.steps} policy steps (preset {args.preset}), "
          f"{minutes:.0f} min on this machine" + (f" ({read} finished runs read from {args.out})"
                                                  if read else ""))
    print(f"{'method':8} {'final return':>14} {'± std':>8} {'normalised':>11}  per seed")
    span = means["oracle"] - means["sac"]
    for method in METHODS:
        values = [results[(method, s)] for s in range(args.seeds)]
        spread = statistics.stdev(values) if len(values) > 1 else 0.0
        normalised = (means[method] - means["sac"]) / span if span else float("nan")
        shown = " ".join(f"{v:.1f}" for v in values)
        print(f"{method:8} {means[method]:14.1f} {spread:8.1f} {normalised:11.2f}  {shown}")
    summary = {"task": args.task, "steps": args.steps, "seeds": args.seeds,
               "preset": args.preset, "results": {f"{m}-{s}": v for (m, s), v in results.items()}}
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
