"""What a sweep trains: its configuration, and the runs it expands to.

Every (task, method, seed, grid point) is one run: a training run folder under `runs`, and,
once it finished, its result folder under `out` (`run.results`). A run's name says what it is,
`<task>-<method>-s<seed>` and one `-<path>=<value>` per grid key, so a sweep repeated with more
seeds or grid values adds runs beside the ones it has.
"""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pixel_fans.run.cli import negated_flag, parse_config
from pixel_fans.run.config import FLAT_NAMES, NOT_HASHED, TrainConfig, flag, leaf_fields
from pixel_fans.run.results import load_result, run_name
from pixel_fans.run.setup import UsageError, check_values, resolve_pixels

METHODS = ("fans", "sac", "oracle")

NOT_COMPARED = (*NOT_HASHED, "run.rerun", "run.rerun_save", "run.tensorboard", "run.save_video")
"""Config paths that say where and how a run ran and what it wrote, not what it learned (the run
identity's `NOT_HASHED` and the outputs): a result whose config differs only in these is the
planned run (`is_done` compares the budget apart)."""


class SweepError(ValueError):
    """A sweep that cannot run as given (the message says what to change)."""


@dataclass(frozen=True)
class SweepConfig:
    """A sweep's command line (`python -m pixel_fans.sweep --help`)."""

    tasks: tuple[str, ...]
    """Tasks to train (`python -m pixel_fans.envs` lists them; `gym:ID` too)."""
    out: str
    """The result folder of the sweep (`results/<sweep>`): one small folder per finished run,
    meant to be committed."""
    methods: tuple[str, ...] = METHODS
    """Methods to train: fans, sac, oracle."""
    seeds: int = 5
    """Seeds per (task, method, grid point): 0 … seeds − 1."""
    preset: str = "cpu"
    """The preset of every run (debug, cpu, paper)."""
    runs: str | None = None
    """Where the run folders go (checkpoints, logs; not committed); default `runs/sweeps/<name
    of out>`."""
    grid: tuple[tuple[str, tuple[str, ...]], ...] = ()
    """Train flags to vary: (config path or flat name, its values); every combination is a
    grid point."""
    address: str | None = None
    """A Ray cluster to join (e.g. `auto` or `ray://head:10001`); None starts a local Ray on
    this machine's cores."""
    cpus_per_run: float = 1.0
    """Ray CPUs each run reserves: its training process (the FN-VAE update worker beside it
    overlaps it)."""
    gpus_per_run: float = 0.0
    """Ray GPUs each run reserves; a fraction packs several runs on one GPU."""
    extra: tuple[str, ...] = ()
    """More train flags for every run (after `--`), e.g. `--pixels --total-steps 20000`."""

    def __post_init__(self) -> None:
        if not self.tasks:
            raise SweepError("--tasks is empty: give at least one task")
        unknown = sorted(set(self.methods) - set(METHODS))
        if unknown or not self.methods:
            raise SweepError(f"--methods {','.join(self.methods)}: use some of "
                             f"{','.join(METHODS)}")
        if self.seeds < 1:
            raise SweepError(f"--seeds {self.seeds}: give at least 1")
        if self.cpus_per_run <= 0 or self.gpus_per_run < 0:
            raise SweepError("--cpus-per-run must be > 0 and --gpus-per-run >= 0")

    @property
    def runs_dir(self) -> Path:
        return Path(self.runs) if self.runs else Path("runs") / "sweeps" / Path(self.out).name


@dataclass(frozen=True)
class PlannedRun:
    """One run of a sweep."""

    name: str
    """`<task>-<method>-s<seed>[-<path>=<value>…]`."""
    argv: tuple[str, ...]
    """Its train flags, but for the run folder (`train_flags`)."""
    config: TrainConfig
    """What those flags parse to."""
    run_dir: Path
    """Its training run folder."""
    result_dir: Path
    """Its result folder."""

    @property
    def steps(self) -> int:
        return self.config.run.total_steps

    def train_flags(self, run_dir: Path) -> list[str]:
        """Its train flags with `--run-dir run_dir` (the folder as the training process sees
        it)."""
        return [*self.argv, "--run-dir", str(run_dir)]


def grid_path(key: str) -> str:
    """A `--grid` key as its config path: `model.k-kl` and `k_kl`-style flat names too."""
    path = key.lstrip("-").replace("-", "_")
    path = FLAT_NAMES.get(path, path)
    if path not in leaf_fields():
        raise SweepError(f"--grid {key}: not a train setting (`python -m pixel_fans.train "
                         "--help` lists them, e.g. model.k-kl)")
    return path


def grid_flags(path: str, value: str) -> list[str]:
    """The train flags that set `path` to `value`: `--model.no-learn-masks` for a false
    boolean, `--model.k-kl 0.05` otherwise."""
    if leaf_fields()[path][2] is not bool:
        return [flag(path), value]
    if value.lower() not in ("true", "false"):
        raise SweepError(f"--grid {path}={value}: a switch takes true or false")
    return [flag(path) if value.lower() == "true" else negated_flag(path)]


def grid_points(grid: tuple[tuple[str, tuple[str, ...]], ...]) -> list[tuple[tuple[str, str], ...]]:
    """Every combination of the grid's values, in the order given: ((path, value), …) each."""
    points: list[tuple[tuple[str, str], ...]] = [()]
    for key, values in grid:
        path = grid_path(key)
        points = [(*point, (path, value)) for point in points for value in values]
    return points


def _parsed(name: str, argv: list[str]) -> TrainConfig:
    """The run's config, or `SweepError` with the train parser's one-line message."""
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors):
            config = parse_config(argv)
        check_values(config, resolve_pixels(config))
    except SystemExit:
        message = errors.getvalue().strip().removeprefix("pixel_fans.train: error: ")
        raise SweepError(f"run {name}: {message}") from None
    except UsageError as error:
        raise SweepError(f"run {name}: {error}") from None
    return config


def plan(sweep: SweepConfig) -> list[PlannedRun]:
    """Every run of `sweep`, each checked as `python -m pixel_fans.train` would check it."""
    runs = []
    for task in sweep.tasks:
        for point in grid_points(sweep.grid):
            for method in sweep.methods:
                for seed in range(sweep.seeds):
                    name = run_name(task, method, seed, point)
                    run_dir = sweep.runs_dir / name
                    argv = ["--preset", sweep.preset, "--task", task, "--method", method,
                            "--seed", str(seed), "--no-rerun",
                            *(arg for path, value in point for arg in grid_flags(path, value)),
                            *sweep.extra]
                    config = _parsed(name, [*argv, "--run-dir", str(run_dir)])
                    runs.append(PlannedRun(name, tuple(argv), config, run_dir,
                                           Path(sweep.out) / name))
    return runs


def compared_values(config: dict[str, Any]) -> dict[str, Any]:
    """A saved config's values by path, without the `NOT_COMPARED` ones."""
    flat: dict[str, Any] = {}
    for section, values in config.items():
        if isinstance(values, dict):
            flat.update({f"{section}.{key}": value for key, value in values.items()})
        else:
            flat[section] = values
    return {path: value for path, value in flat.items() if path not in NOT_COMPARED}


def is_done(run: PlannedRun) -> bool:
    """Whether the run's result folder holds it finished. A result of fewer steps is not done
    (its run trains on); `SweepError` where it holds more steps or another config (a result is
    never overwritten by another experiment)."""
    result = load_result(run.result_dir)
    if result is None:
        return False
    planned = compared_values(json.loads(run.config.to_json()))
    # read through the config class, so a field added since the result was saved takes its
    # default: the value the older version ran with
    saved = compared_values(json.loads(TrainConfig.from_json(json.dumps(result.config)).to_json()))
    differ = sorted(path for path in planned.keys() | saved.keys()
                    if planned.get(path) != saved.get(path))
    if differ:
        raise SweepError(f"{run.result_dir} holds a run of another config (it differs in "
                         f"{', '.join(differ[:4])}): give another --out, or remove that folder")
    if result.total_steps > run.steps:
        raise SweepError(f"{run.result_dir} holds a run of {result.total_steps} steps, more "
                         f"than the {run.steps} planned: give another --out")
    return result.total_steps == run.steps
