"""Checks before any training starts: config values, device, run directory, resume target,
off-screen rendering.

Each problem raises `UsageError` with one line that says what to do; `python -m pixel_fans.train`
prints it and exits 2, before anything is written or trained.
"""

from __future__ import annotations

import errno
import importlib
import math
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
from pixel_fans.run.config import (
    TrainConfig,
    flag,
    get_path,
    leaf_fields,
    observes_pixels,
    with_values,
)
from pixel_fans.run.folder import FolderRefused, check_contained, check_fresh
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
    if not config.env.task.startswith(GYM_PREFIX):
        try:
            get_task(config.env.task)
        except UnknownTask as error:
            raise UsageError(str(error)) from error
    return observes_pixels(config.env)


def make_run_env(config: TrainConfig, role: str) -> tuple[gym.Env, EnvSpec]:
    """The run's env for `role` (`env` for training, `eval` for evaluation: each its own seed
    from the run's), with the task options and observation settings of `config`; a
    `UsageError` for an unknown task, a missing suite or a bad option."""
    options: dict[str, Any] = dict(pixels=resolve_pixels(config), image_size=config.env.image_size,
                                   frame_stack=config.env.frame_stack, camera=config.env.camera)
    try:
        options.update(parse_task_options(config.env.task, config.env.task_options))
        return make_env(config.env.task, seed=derive_seed(config.run.seed, role), **options)
    except (MissingSuite, ValueError) as error:  # unknown task, gym id problems, bad sizes
        raise UsageError(str(error)) from error


POSITIVE = ("run.total_steps", "run.init_episodes", "run.init_updates", "run.sequence_length",
            "run.model_batch", "run.replay_size", "run.eval_episodes", "run.checkpoint_every",
            "run.keep_checkpoints", "run.log_every", "run.rerun_every", "run.model_every",
            "env.frame_stack", "model.latent_dim", "model.theta_s_dim", "model.theta_r_dim",
            "model.inference_hidden", "model.lstm_hidden", "model.cf_dynamics_hidden",
            "model.dynamics_hidden", "model.decoder_hidden", "model.learning_rate",
            "model.mask_learning_rate", "model.pixel_std", "model.reward_std",
            "model.mask_tau_start", "model.mask_tau_end", "sac.batch_size", "sac.hidden_dim",
            "sac.hidden_layers", "sac.actor_lr", "sac.critic_lr", "sac.alpha_lr")
"""Config values that only work above 0 (counts, sizes, rates, temperatures)."""
NON_NEGATIVE = ("run.start_steps", "run.eval_every", "run.threads", "run.init_threads",
                "run.model_burn_in",
                "model.k_rec", "model.k_pred", "model.k_kl", "model.k_kl_theta_s",
                "model.k_kl_policy", "model.k_sparse", "model.k_smooth",
                "model.w_s_s", "model.w_a_s", "model.w_theta_s_s", "model.w_s_r", "model.w_a_r",
                "model.w_theta_s_theta_s", "model.w_theta_r_theta_r", "model.w_s_o",
                "model.kl_free_nats", "model.grad_clip_norm", "model.mask_warmup_steps",
                "sac.critic_grad_clip", "policy.input_clip")
"""Config values that may be 0 (weights, clips, schedules that 0 turns off) but not below."""


MAX_SEED = 2**32 - 1
"""Seeds numpy's, torch's and Python's generators all take."""
MAX_THREADS_PER_CORE = 4


def check_values(config: TrainConfig, pixels: bool) -> None:
    """Budgets, sizes and counts that cannot work, and sinks that cannot be written."""
    if config.run.tensorboard:
        try:
            check_tensorboard()
        except TensorBoardUnavailable as error:
            raise UsageError(str(error)) from error
    for path in leaf_fields():
        value = get_path(config, path)
        if isinstance(value, float) and not math.isfinite(value):
            raise UsageError(f"{flag(path)} {value}: give a finite number")
    if not 0 <= config.run.seed <= MAX_SEED:
        raise UsageError(f"--seed {config.run.seed}: give a seed from 0 to {MAX_SEED}")
    cores = os.cpu_count() or 1
    for path in ("run.threads", "run.init_threads"):
        if get_path(config, path) > MAX_THREADS_PER_CORE * cores:
            raise UsageError(f"{flag(path)} {get_path(config, path)}: this machine has {cores} "
                             f"cores; give at most {MAX_THREADS_PER_CORE * cores} (0: torch's "
                             "default)")
    for path in POSITIVE:
        value = get_path(config, path)
        if not value > 0:
            raise UsageError(f"{flag(path)} must be a positive number, got {value}")
    for path in NON_NEGATIVE:
        value = get_path(config, path)
        if not value >= 0:
            raise UsageError(f"{flag(path)} must be >= 0, got {value}")
    for path in ("sac.gamma", "sac.tau"):
        if not 0 < get_path(config, path) <= 1:
            raise UsageError(f"{flag(path)} must be in (0, 1], got {get_path(config, path)}")
    warmup = config.model.mask_warmup_steps
    if warmup and warmup >= config.run.init_updates:
        raise UsageError(f"--mask-warmup-updates {warmup} leaves none of the "
                         f"{config.run.init_updates} --init-updates to learn the graph; lower it")
    if not 0 < config.run.model_lr_decay <= 1:
        raise UsageError(f"--model-lr-decay must be in (0, 1], got {config.run.model_lr_decay} "
                         "(1: a constant learning rate)")
    if pixels:
        try:
            conv_geometry(config.env.image_size)
        except ValueError as error:
            raise UsageError(f"--image-size {config.env.image_size}: {error} "
                             f"(minimum {MIN_IMAGE_SIZE})") from error
    if config.env.env_module:
        try:
            importlib.import_module(config.env.env_module)
        except ImportError as error:
            raise UsageError(f"--env-module {config.env.env_module}: {error}") from error


def check_fits(config: TrainConfig, spec: EnvSpec, replay_bytes: int) -> None:
    """What needs the env: model windows within an episode, a replay within the memory free."""
    longest = spec.episode_length
    if config.run.sequence_length > longest:
        raise UsageError(f"--sequence-length {config.run.sequence_length} is longer than an "
                         f"episode of {spec.task} ({longest} steps); give at most {longest}")
    free = available_memory()
    if free is not None and replay_bytes > free:
        raise UsageError(f"the replay of --replay-size {config.run.replay_size} takes "
                         f"{replay_bytes / 2**30:.1f} GiB, more than the {free / 2**30:.1f} GiB "
                         "of memory free; lower --replay-size (or --image-size)")


def available_memory() -> int | None:
    """Bytes of memory free for a new allocation (Linux's MemAvailable), None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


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


RESUME_OVERRIDES = ("run.total_steps", "run.device", "run.threads", "run.rerun_spawn",
                    "run.rerun_connect", "env.env_module")
"""The config fields a resumed run may take from the command line instead of its saved config:
its budget, and where and how it runs; `--env-module` only as the saved config names it (so
that a resume runs no code its command line did not name)."""


def prepare_run(config: TrainConfig, overrides: Collection[str] = ()
                ) -> tuple[TrainConfig, Path, bool]:
    """`(config, run_dir, resuming)`: the saved config when resuming (with the fields named in
    `overrides`, a subset of RESUME_OVERRIDES, taken from `config`), else this one.

    Nothing is created here: the trainer makes the run dir once every check has passed.
    """
    unknown = sorted(set(overrides) - set(RESUME_OVERRIDES))
    if unknown:
        raise ValueError(f"a resumed run cannot override {unknown}")
    if config.run.resume:
        run_dir = Path(config.run.resume)
        _check_not_busy(run_dir)
        check_folder(run_dir, fresh=False)
        saved = run_dir / "config.json"
        if not saved.is_file() or not checkpoint_paths(run_dir):
            raise UsageError(f"--resume {run_dir}: no run there (it needs config.json and "
                             "checkpoints/); start a new run without --resume")
        try:
            resumed = TrainConfig.from_json(saved.read_text())
        except ValueError as error:
            raise UsageError(f"--resume {run_dir}: {error}") from error
        module = resumed.env.env_module
        if module and module != config.env.env_module:
            raise UsageError(f"--resume {run_dir}: its config imports {module} (--env-module); "
                             f"resume with --env-module {module} to allow that code to run")
        resumed = with_values(resumed, {"run.resume": str(run_dir), "run.run_dir": str(run_dir),
                                        **{path: get_path(config, path) for path in overrides}})
        check_writable(run_dir)
        return resumed, run_dir, True
    run_dir = Path(config.run.run_dir or os.path.join(
        "runs", f"{config.env.task.replace(':', '_')}-{config.method}-{config.run.seed}"))
    _check_not_busy(run_dir)
    check_folder(run_dir, fresh=True)
    check_writable(run_dir)
    return with_values(config, {"run.run_dir": str(run_dir)}), run_dir, False


def check_folder(run_dir: Path, fresh: bool) -> None:
    """No symbolic link inside `run_dir`; for a new run (`fresh`), no run there already and
    nothing of the user's (`run/folder.py`)."""
    try:
        check_contained(run_dir)
        if fresh and checkpoint_paths(run_dir):
            raise UsageError(f"{run_dir} already holds a run; continue it with --resume "
                             f"{run_dir} or pick another --run-dir")
        if fresh:
            check_fresh(run_dir)
    except (FolderRefused, OSError) as error:
        raise UsageError(str(error)) from error


def _check_not_busy(run_dir: Path) -> None:
    try:
        check_not_busy(run_dir)
    except RunFolderBusy as error:
        raise UsageError(str(error)) from error
    except OSError as error:  # a name too long, a folder that cannot be read
        raise UsageError(f"run dir {run_dir}: {error.strerror or error}; choose another with "
                         "--run-dir") from error


def check_resume_budget(config: TrainConfig, run_dir: Path, state: Mapping[str, Any]) -> None:
    """A resumed run must have steps left: a finished one needs a larger --total-steps."""
    done = int(state["policy_steps"])
    if state.get("finished") and config.run.total_steps <= done:
        raise UsageError(f"{run_dir} has finished its {done} policy steps; to train it on, "
                         f"resume with --total-steps N for an N above {done}")
    if config.run.total_steps < done:
        raise UsageError(f"--total-steps {config.run.total_steps}: {run_dir} has taken {done} "
                         "policy steps already; give a larger budget")
