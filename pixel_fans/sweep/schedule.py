"""Running a sweep's runs on Ray: a local Ray by default, or a cluster (`--address`).

Each run is one Ray task that reserves `cpus_per_run` CPUs and `gpus_per_run` GPUs and runs
`python -m pixel_fans.train` over its run folder (`run.jobs.train_run`: started, resumed from
its checkpoint, or only read when it finished). The task returns the run's result files, and
this process writes them under `out`: on a cluster the run folders stay on the nodes (resuming
one needs the same node or a shared file system), the results come back here.
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from pixel_fans.run.jobs import STOP_TIMEOUT_S, train_run
from pixel_fans.run.results import WALL_TIME, read_result_files, write_result_files
from pixel_fans.sweep.plan import PlannedRun, SweepConfig, SweepError, is_done, plan


class SweepInterrupted(Exception):
    """Ctrl-C or SIGTERM stopped the sweep; the running runs stopped with checkpoints."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def execute_run(run_dir: str, argv: list[str], steps: int, log: str, cpus: float,
                gpus: float) -> dict[str, str]:
    """A Ray task's body: the run brought to `steps` policy steps, its training time appended
    to RUN_DIR/wall_time.jsonl (with the CPUs and GPUs it held; a failed or interrupted
    process's too, as it was spent); its result files."""
    folder, start, trained = Path(run_dir), time.monotonic(), True
    try:
        trained = train_run(folder, argv, steps, Path(log))
    finally:
        if trained and folder.is_dir():
            record = {"seconds": round(time.monotonic() - start, 1), "cpus": cpus,
                      "gpus": gpus, "host": platform.node()}
            with open(folder / WALL_TIME, "a") as handle:
                handle.write(json.dumps(record, sort_keys=True) + "\n")
    return read_result_files(folder)


@dataclass
class SweepOutcome:
    """What a sweep did."""

    planned: int
    """Runs in the sweep."""
    already: int
    """Runs whose results were there before (not started)."""
    trained: list[str]
    """Runs this call brought to a finished result."""
    failed: dict[str, str]
    """Runs that failed, with the one-line reason."""


def _clock(seconds: float) -> str:
    seconds = round(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _start_ray(sweep: SweepConfig) -> Any:
    import ray

    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                               "logging_level": logging.ERROR, "configure_logging": True}
    if sweep.address is None:
        options.update(num_cpus=os.cpu_count() or 1, object_store_memory=200 * 2 ** 20)
    else:
        options["address"] = sweep.address
    ray.init(**options)
    return ray


def _slots(ray: Any, sweep: SweepConfig) -> int:
    """How many runs the cluster holds at once; `SweepError` where it cannot hold one."""
    resources = ray.cluster_resources()
    cpus, gpus = resources.get("CPU", 0.0), resources.get("GPU", 0.0)
    if sweep.cpus_per_run > cpus or sweep.gpus_per_run > gpus:
        raise SweepError(f"each run asks for {sweep.cpus_per_run:g} CPUs and "
                         f"{sweep.gpus_per_run:g} GPUs, the Ray cluster has {cpus:g} and "
                         f"{gpus:g}: lower --cpus-per-run / --gpus-per-run")
    slots = math.floor(cpus / sweep.cpus_per_run + 1e-9)
    if sweep.gpus_per_run:
        slots = min(slots, math.floor(gpus / sweep.gpus_per_run + 1e-9))
    return max(slots, 1)


def run_sweep(sweep: SweepConfig, progress_every: float = 30.0,
              stream: IO[str] = sys.stdout) -> SweepOutcome:
    """Train every run of `sweep` whose result is not in `sweep.out` yet, writing each result
    as its run finishes; a progress line at each finish and every `progress_every` seconds."""
    runs = plan(sweep)
    todo = [run for run in runs if not is_done(run)]
    outcome = SweepOutcome(len(runs), len(runs) - len(todo), [], {})
    say = lambda line: print(f"sweep: {line}", file=stream, flush=True)  # noqa: E731
    say(f"{len(runs)} runs, {outcome.already} already in {sweep.out}, {len(todo)} to train "
        f"(run folders and logs in {sweep.runs_dir})")
    if not todo:
        return outcome
    ray = _start_ray(sweep)
    received: list[int] = [signal.SIGINT]

    def stop(signum: int, frame: object) -> None:
        received[0] = signum
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)  # SIGTERM as Ctrl-C (Ray's would abort)
    pending: dict[Any, PlannedRun] = {}
    # a local Ray's workers share this file system: absolute paths; a cluster's nodes resolve
    # the relative ones against their own working directory
    where = (lambda path: path.resolve()) if sweep.address is None else (lambda path: path)
    try:
        slots = _slots(ray, sweep)
        task = ray.remote(num_cpus=sweep.cpus_per_run, num_gpus=sweep.gpus_per_run,
                          max_retries=0)(execute_run)
        for run in todo:
            run_dir, log = where(run.run_dir), where(sweep.runs_dir / f"{run.name}.log")
            pending[task.remote(str(run_dir), run.train_flags(run_dir), run.steps, str(log),
                                sweep.cpus_per_run, sweep.gpus_per_run)] = run
        start, finished = time.monotonic(), 0
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=progress_every)
            for ref in ready:
                run = pending.pop(ref)
                try:
                    write_result_files(run.result_dir, ray.get(ref))
                    outcome.trained.append(run.name)
                except ray.exceptions.RayTaskError as error:
                    cause = error.cause if isinstance(error.cause, Exception) else error
                    outcome.failed[run.name] = str(cause).strip().splitlines()[-1]
                    say(f"{run.name} failed: {outcome.failed[run.name]}")
                finished += 1
            running = min(slots, len(pending))
            eta = ""
            if finished and pending:  # at the rate runs have finished so far
                eta = f", ETA {_clock((time.monotonic() - start) / finished * len(pending))}"
            say(f"{outcome.already + len(outcome.trained)} done, {running} running, "
                f"{len(pending) - running} left{eta}")
    except KeyboardInterrupt:
        for ref in pending:  # each task's training process gets SIGTERM: it checkpoints
            ray.cancel(ref, force=False)
        ray.wait(list(pending), num_returns=len(pending), timeout=STOP_TIMEOUT_S)
        raise SweepInterrupted(received[0]) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
        ray.shutdown()
    return outcome
