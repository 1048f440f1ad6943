"""Checks before any training starts: config values, device, run directory, resume target,
off-screen rendering.

Each problem raises `UsageError` with one line that says what to do; `python -m pixel_fans.train`
prints it and exits 2, before anything is written or trained.
"""

from __future__ import annotations

import dataclasses
import errno
import importlib
import os
import sys
import tempfile
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

from pixel_fans.encoders.cnn import MIN_IMAGE_SIZE, conv_geometry
from pixel_fans.envs import make_env
from pixel_fans.envs.registry import (
    GYM_PREFIX,
    MissingSuite,
    UnknownTask,
    get_task,
    parse_task_options,
)
from pixel_fans.envs.rendering import RenderingUnavailable, probe_offscreen
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.run.checkpoint import checkpoint_paths
from pixel_fans.run.config import TrainConfig
from pixel_fans.run.lock import RunFolderBusy, check_not_busy
from pixel_fans.run.tensorboard import TensorBoardUnavailable
from pixel_fans.run.tensorboard import check_available as check_tensorboard
from pixel_fans.seeding import derive_seed


class UsageError(ValueError):
    """Bad input: reported as one line, exit status 2."""


def resolve_device(name: str) -> torch.device:
    """`auto` → CUDA when available, else the CPU; `cuda` without CUDA is an error."""
    if name == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda, but torch sees no CUDA device; use --device auto or cpu")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def resolve_pixels(config: TrainConfig) -> bool:
    """The observation mode: the flag, else the task's paper default (gym: tasks: symbolic)."""
    if config.task.startswith(GYM_PREFIX):
        return bool(config.pixels)
    try:
        entry = get_task(config.task)
    except UnknownTask as error:
        raise UsageError(str(error)) from error
    return entry.pixels_default if config.pixels is None else config.pixels


def make_run_env(config: TrainConfig, role: str) -> tuple[gym.Env, EnvSpec]:
    """The run's env for `role` (`env` for training, `eval` for evaluation: each its own seed
    from the run's), with the task options and observation settings of `config`; a
    `UsageError` for an unknown task, a missing suite or a bad option."""
    options: dict[str, Any] = dict(pixels=resolve_pixels(config), image_size=config.image_size,
                                   frame_stack=config.frame_stack, camera=config.camera)
    try:
        options.update(parse_task_options(config.task, config.task_options))
        return make_env(config.task, seed=derive_seed(config.seed, role), **options)
    except (MissingSuite, ValueError) as error:  # unknown task, gym id problems, bad sizes
        raise UsageError(str(error)) from error


def check_values(config: TrainConfig, pixels: bool) -> None:
    """Budgets, sizes and counts that cannot work, and sinks that cannot be written."""
    if config.tensorboard:
        try:
            check_tensorboard()
        except TensorBoardUnavailable as error:
            raise UsageError(str(error)) from error
    positive = ["total_steps", "init_episodes", "init_updates", "sequence_length", "model_batch",
                "sac_batch", "replay_size", "latent_dim", "theta_s_dim", "theta_r_dim",
                "eval_episodes", "checkpoint_every", "keep_checkpoints", "log_every",
                "rerun_every", "model_every"]
    for name in positive:
        value = getattr(config, name)
        if value < 1:
            flag = "--" + name.replace("_", "-")
            raise UsageError(f"{flag} must be a positive number, got {value}")
    for name in ("start_steps", "eval_every", "threads", "sparsity_weight",
                 "mask_warmup_updates", "critic_grad_clip", "input_clip", "refresh_theta_every",
                 "model_burn_in"):
        if getattr(config, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 0")
    if config.mask_warmup_updates and config.mask_warmup_updates >= config.init_updates:
        raise UsageError(f"--mask-warmup-updates {config.mask_warmup_updates} leaves none of the "
                         f"{config.init_updates} --init-updates to learn the graph; lower it")
    if not 0 < config.model_lr_decay <= 1:
        raise UsageError(f"--model-lr-decay must be in (0, 1], got {config.model_lr_decay} "
                         "(1: a constant learning rate)")
    if config.frame_stack < 1:
        raise UsageError(f"--frame-stack must be at least 1, got {config.frame_stack}")
    if pixels:
        try:
            conv_geometry(config.image_size)
        except ValueError as error:
            raise UsageError(f"--image-size {config.image_size}: {error} "
                             f"(minimum {MIN_IMAGE_SIZE})") from error
    if config.env_module:
        try:
            importlib.import_module(config.env_module)
        except ImportError as error:
            raise UsageError(f"--env-module {config.env_module}: {error}") from error


def check_writable(folder: Path) -> None:
    """That `folder` can be written (or created), without leaving anything behind.

    Tried for real (a temporary file in it, or a temporary folder in its nearest existing parent)
    because permission bits say nothing for root, a read-only mount or a path under a file.
    """
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    try:
        if existing == folder and folder.is_dir():
            with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-check-"):
                pass
        elif existing.is_dir():
            os.rmdir(tempfile.mkdtemp(dir=existing, prefix=".write-check-"))
        else:
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(existing))
    except OSError as error:
        raise UsageError(f"run dir {folder} is not writable ({error.strerror}: "
                         f"{error.filename or existing}); choose another with --run-dir") from error


def check_rendering(spec: EnvSpec) -> None:
    """Pixel tasks on MuJoCo: one tiny off-screen render now, before anything is written.

    Envs create their camera at the first observation; without this a missing GL backend would
    surface only after the run dir, config and metrics file exist. MuJoCo is in `sys.modules`
    exactly when the task's suite (Meta-World, gymnasium MuJoCo, robosuite) is MuJoCo-based.
    """
    if spec.pixels and "mujoco" in sys.modules:
        try:
            probe_offscreen()
        except RenderingUnavailable as error:
            raise UsageError(str(error)) from error


RESUME_OVERRIDES = ("total_steps", "device", "threads", "rerun_spawn", "rerun_connect")
"""The config fields a resumed run may take from the command line instead of its saved config:
its budget, and where and how it runs."""


def prepare_run(config: TrainConfig, overrides: Collection[str] = ()
                ) -> tuple[TrainConfig, Path, bool]:
    """`(config, run_dir, resuming)`: the saved config when resuming (with the fields named in
    `overrides`, a subset of RESUME_OVERRIDES, taken from `config`), else this one.

    Nothing is created here: the trainer makes the run dir once every check has passed.
    """
    unknown = sorted(set(overrides) - set(RESUME_OVERRIDES))
    if unknown:
        raise ValueError(f"a resumed run cannot override {unknown}")
    if config.resume:
        run_dir = Path(config.resume)
        _check_not_busy(run_dir)
        saved = run_dir / "config.json"
        if not saved.is_file() or not checkpoint_paths(run_dir):
            raise UsageError(f"--resume {run_dir}: no run there (it needs config.json and "
                             "checkpoints/); start a new run without --resume")
        try:
            resumed = TrainConfig.from_json(saved.read_text())
        except ValueError as error:
            raise UsageError(f"--resume {run_dir}: {error}") from error
        resumed = dataclasses.replace(resumed, resume=str(run_dir), run_dir=str(run_dir),
                                      **{name: getattr(config, name) for name in overrides})
        check_writable(run_dir)
        return resumed, run_dir, True
    run_dir = Path(config.run_dir or os.path.join(
        "runs", f"{config.task.replace(':', '_')}-{config.method}-{config.seed}"))
    _check_not_busy(run_dir)
    if checkpoint_paths(run_dir):
        raise UsageError(f"{run_dir} already holds a run; continue it with --resume {run_dir} "
                         "or pick another --run-dir")
    check_writable(run_dir)
    return dataclasses.replace(config, run_dir=str(run_dir)), run_dir, False


def _check_not_busy(run_dir: Path) -> None:
    try:
        check_not_busy(run_dir)
    except (RunFolderBusy, OSError) as error:
        raise UsageError(str(error)) from error


def check_resume_budget(config: TrainConfig, run_dir: Path, state: Mapping[str, Any]) -> None:
    """A resumed run must have steps left: a finished one needs a larger --total-steps."""
    done = int(state["policy_steps"])
    if state.get("finished") and config.total_steps <= done:
        raise UsageError(f"{run_dir} has finished its {done} policy steps; to train it on, "
                         f"resume with --total-steps N for an N above {done}")
    if config.total_steps < done:
        raise UsageError(f"--total-steps {config.total_steps}: {run_dir} has taken {done} "
                         "policy steps already; give a larger budget")
