"""One training run as a job of a larger experiment: started, resumed or only read.

`bench.learning` and `python -m pixel_fans.sweep` run many `python -m pixel_fans.train`
processes; each is a job over one run folder, and repeating the experiment must not redo what
finished nor lose what was interrupted. `train_run` is that rule, in one place.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from pixel_fans.run.config import TrainConfig
from pixel_fans.run.results import final_row

TRAIN = [sys.executable, "-m", "pixel_fans.train"]
"""The command line of a training process."""
STOP_TIMEOUT_S = 120.0
"""How long an interrupted job waits for its training process to checkpoint and end."""


def run_finished(run_dir: Path, steps: int) -> bool:
    """Whether `run_dir` holds a run of `steps` policy steps that wrote its final row."""
    saved, metrics = run_dir / "config.json", run_dir / "metrics.jsonl"
    if not (saved.is_file() and metrics.is_file()):
        return False
    budget = TrainConfig.from_json(saved.read_text()).run.total_steps
    return budget == steps and final_row(metrics.read_text()) is not None


def _end_with_parent() -> None:
    """In the child before exec (Linux): SIGTERM when the process that started it dies, so that
    a training process whose job runner was killed writes its checkpoint and ends, instead of
    training on unwatched."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def train_run(run_dir: Path, argv: list[str], steps: int, log: Path,
              cores: int | None = None) -> bool:
    """Bring `run_dir` to a finished run of `steps` policy steps: nothing to do if it is one,
    `--resume` (with `--total-steps steps`) if it holds a checkpoint, else a new run with the
    train flags `argv` (which name `run_dir`). The process's output is appended to `log`.
    cores: the CPU cores the job may use, where several run at once: its process gets
    OMP_NUM_THREADS=cores, torch's default thread count, which the model initialisation takes
    (`--run.init-threads 0`; None: the environment's, e.g. Ray's for a sweep's run).

    Returns whether this call trained (False: the finished run was only read); raises
    `RuntimeError` where the run holds more steps than asked or the process failed. On
    `KeyboardInterrupt` (Ctrl-C, or a cancelled Ray task) the training process gets SIGTERM,
    writes its checkpoint and ends before the interrupt goes on."""
    saved = run_dir / "config.json"
    budget = TrainConfig.from_json(saved.read_text()).run.total_steps if saved.is_file() else None
    if budget is not None and budget > steps:
        raise RuntimeError(f"{run_dir} holds a run of {budget} steps, more than the {steps} "
                           "asked for; give another output folder")
    if run_finished(run_dir, steps):
        return False
    command = [*TRAIN, *argv]
    if (run_dir / "checkpoints").is_dir():
        command = [*TRAIN, "--resume", str(run_dir), "--total-steps", str(steps)]
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as handle:
        environment = None if cores is None else {**os.environ, "OMP_NUM_THREADS": str(cores)}
        process = subprocess.Popen(command, stdout=handle, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL, preexec_fn=_end_with_parent,
                                   env=environment)
        try:
            while process.poll() is None:  # polled: an interrupt is taken within 0.2 s
                time.sleep(0.2)
        except KeyboardInterrupt:
            process.send_signal(signal.SIGTERM)  # it writes a checkpoint and exits 143
            try:
                process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
            raise
        code = process.returncode
    if code != 0 or not run_finished(run_dir, steps):
        raise RuntimeError(f"{run_dir.name}: the training process exited with {code} "
                           f"(its output: {log})")
    return True
