"""`python -m pixel_fans.bench.train_speed`: policy-learning speed per method and task, and where
each step's time goes.

Each case is a real `pixel_fans.train` run (the cpu preset's model and schedule, with its own
initialisation on symbolic tasks, so that the learned graph sizes the policy's inputs as in a
real run, and a short one on pixels; `--start-steps` of random actions, then the policy
acting). Its rows of
`perf/ms_per_step/<part>` (`run/timing.py`) after the random steps are averaged: acting, the env
step (with its render on pixels), perception (the FN-VAE's θ and state filter), adding to replay,
the main thread's share of the model update (sampling, syncing, waiting for its thread), the
model update's own time on its thread (overlapping the rest), the SAC update (its replay
sampling included), logging, evaluation and checkpoints; `total` is the wall time of a step. Then
the goals of issue 25: a FANS-RL step on symbolic Half-Cheetah at most 1.5× a SAC step, and the
pixel Sawyer-Peg policy phase at 32 px at least 0.25× the env's own pixel step rate (measured
here too, random actions). The figures are this machine's; the table says which it is.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from pixel_fans.bench.envs import env_rate
from pixel_fans.run.config import preset_config, with_values
from pixel_fans.run.timing import PREFIX

PARTS = ("act", "env", "perceive", "replay_add", "model_wait", "model_thread", "sac", "log",
         "evaluate", "checkpoint")
SYMBOLIC_TASK, PIXEL_TASK = "half_cheetah_wind_aep", "sawyer_peg"
REPORTS = 5
"""perf rows averaged per case (one per `--log-every`)."""
MAX_STEP_RATIO = 1.5
MIN_PIXEL_SHARE = 0.25


@dataclass(frozen=True)
class Case:
    task: str
    pixels: bool
    image_size: int
    method: str
    steps: int
    """Policy steps after the random ones."""


@dataclass(frozen=True)
class Measured:
    case: Case
    parts: dict[str, float]
    """ms per policy step of each part, and `total`."""

    @property
    def rate(self) -> float:
        return 1000.0 / self.parts["total"]


def cases(quick: bool) -> list[Case]:
    symbolic = 200 if quick else 2_000
    pixel = 20 if quick else 200
    found = [Case(SYMBOLIC_TASK, False, 0, method, symbolic) for method in ("sac", "fans")]
    sizes = (16,) if quick else (32, 64)
    found += [Case(PIXEL_TASK, True, size, method, pixel) for size in sizes
              for method in ("sac", "fans")]
    return found


def measure(case: Case, preset: str) -> Measured:
    """One run of `case`; its perf rows after the random steps, averaged over the rows. The
    random steps take the first log interval, so the first row is theirs alone."""
    from pixel_fans.run.loop import run

    log_every = max(case.steps // REPORTS, 1)
    random_steps = log_every
    with tempfile.TemporaryDirectory(prefix="pixel_fans_speed_") as folder:
        values = {"task": case.task, "pixels": case.pixels, "method": case.method,
                  "start_steps": random_steps,
                  "total_steps": random_steps + case.steps, "eval_every": 0,
                  "eval_episodes": 1, "log_every": log_every, "no_rerun": True,
                  "checkpoint_every": 10 * (random_steps + case.steps),
                  "run_dir": str(Path(folder) / "run")}
        if case.pixels:  # a short initialisation: the preset's takes 10 min on pixels
            values.update(image_size=case.image_size, init_episodes=2, init_updates=5)
        run(with_values(preset_config(preset), values))
        lines = (Path(folder) / "run" / "metrics.jsonl").read_text().splitlines()
    reports = [row for row in map(json.loads, lines) if PREFIX + "total" in row][1:]
    parts = {name: statistics.fmean(row.get(PREFIX + name, 0.0) for row in reports)
             for name in (*PARTS, "total")}
    return Measured(case, parts)


def table(measured: list[Measured], env_rates: dict[int, float]) -> str:
    head = f"{'task':<22} {'px':>3} {'method':<6} {'steps/s':>8} " + " ".join(
        f"{part:>12}" for part in PARTS)
    lines = [head]
    for item in measured:
        case = item.case
        lines.append(f"{case.task:<22} {case.image_size or '-':>3} {case.method:<6} "
                     f"{item.rate:>8.1f} " + " ".join(f"{item.parts[part]:>12.2f}"
                                                      for part in PARTS))
    by = {(item.case.task, item.case.image_size, item.case.method): item for item in measured}
    lines.append("")
    for (task, size, method), item in by.items():
        if method != "fans" or (task, size, "sac") not in by:
            continue
        ratio = item.parts["total"] / by[(task, size, "sac")].parts["total"]
        goal = f" (goal <= {MAX_STEP_RATIO}: {'met' if ratio <= MAX_STEP_RATIO else 'not met'})" \
            if task == SYMBOLIC_TASK else ""
        lines.append(f"FANS-RL step / SAC step, {task} {size or 'symbolic'}: {ratio:.2f}{goal}")
    for size, rate in env_rates.items():
        fans = by.get((PIXEL_TASK, size, "fans"))
        if fans is not None:
            share = fans.rate / rate
            goal = (f" (goal >= {MIN_PIXEL_SHARE} at 32 px: "
                    f"{'met' if share >= MIN_PIXEL_SHARE else 'not met'})") if size == 32 else ""
            lines.append(f"{PIXEL_TASK} {size} px: FANS-RL policy {fans.rate:.1f} steps/s, "
                         f"the env alone {rate:.1f}: {share:.2f}×{goal}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.train_speed",
                                     description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true",
                        help="tiny budgets and 16 px (what the test runs); not for the figures")
    parser.add_argument("--preset", default="cpu", help="the model and schedule (default cpu)")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    measured = [measure(case, "debug" if args.quick else args.preset)
                for case in cases(args.quick)]
    sizes = sorted({item.case.image_size for item in measured if item.case.pixels})
    env_rates = {size: env_rate(PIXEL_TASK, True, size, 40 if args.quick else 300)[0]
                 for size in sizes}
    print(f"train_speed on {platform.node() or 'this machine'} ({os.cpu_count()} cores), preset "
          f"{'debug' if args.quick else args.preset}; ms per policy step, "
          f"{time.perf_counter() - started:.0f} s")
    print(table(measured, env_rates))


if __name__ == "__main__":
    main()
