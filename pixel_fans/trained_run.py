"""A finished (or checkpointed) run rebuilt from its directory, for tools that use its policy.

The run is rebuilt the way training builds it, by the trainer's own pieces: the resolved config
(RUN_DIR/config.json), a `Trainer` for the env, model, SAC and policy inputs, and
`Trainer.restore` with the newest readable checkpoint. `restore` leaves the trainer's
evaluation env and perception untouched: a fresh env (seeded for evaluation, its change schedule
from episode 0) and a fresh FN-VAE carry, so a rollout of one checkpoint repeats exactly.
"""

from __future__ import annotations

from pathlib import Path

import torch

from pixel_fans.checkpoint import load_latest
from pixel_fans.config import TrainConfig
from pixel_fans.run_setup import resolve_device
from pixel_fans.trainer import Trainer


class RunDirError(ValueError):
    """The directory holds no run this version can rebuild (the message says why)."""


def load_config(run_dir: Path) -> TrainConfig:
    """The run's resolved config; RunDirError when RUN_DIR holds none."""
    path = run_dir / "config.json"
    if not path.is_file():
        raise RunDirError(f"{run_dir} holds no config.json: not a pixel_fans run directory")
    try:
        return TrainConfig.from_json(path.read_text())
    except ValueError as error:
        raise RunDirError(f"{run_dir}: {error}") from error


def restore_trainer(run_dir: Path, device: str = "auto") -> tuple[Trainer, Path]:
    """A `Trainer` restored from the newest readable checkpoint of `run_dir`, and that checkpoint.

    The caller closes the trainer. Raises RunDirError without config.json or for a checkpoint
    this version's model cannot load; `NoCheckpoint` without checkpoints.
    """
    config = load_config(run_dir)
    state, checkpoint = load_latest(run_dir)
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    trainer = Trainer(config, run_dir, resolve_device(device))
    try:
        trainer.restore(state)
    except (RuntimeError, KeyError) as error:  # torch's load_state_dict: keys or shapes
        trainer.close()
        reason = " ".join(str(error).split())[:240] or repr(error)
        raise RunDirError(f"{checkpoint} does not fit the model this version builds from "
                          f"{run_dir / 'config.json'} ({reason}); use it with the version "
                          "that trained it") from error
    return trainer, checkpoint
