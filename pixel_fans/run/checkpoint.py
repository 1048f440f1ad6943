"""Checkpoints: atomic, versioned, pruned to the newest K, loaded without executing pickles.

A checkpoint is one dict (models, optimisers, replay, counters, RNG states, env schedule state)
saved with `torch.save`. Numpy arrays travel as tensors tagged `{"__numpy__": tensor}` so that
`torch.load(weights_only=True)` can read everything back: that loader builds only tensors and plain
containers and refuses any other pickled object, so a tampered file cannot run code.

Writing goes to a temporary file that is flushed, fsync'ed and renamed over the final name, so a
crash mid-write leaves the previous checkpoints intact; `load_latest` skips a truncated or corrupt
newest file with a warning and takes the one before.
"""

from __future__ import annotations

import os
import pickle
import re
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT_VERSION = 2
"""2: the FN-VAE holds mask warm-up and masked-input tracking buffers (1 had neither)."""
CHECKPOINT_DIR = "checkpoints"
_NAME = re.compile(r"^step_(\d+)\.pt$")


class NoCheckpoint(FileNotFoundError):
    """The run directory holds no readable checkpoint."""


class UnsafeCheckpoint(RuntimeError):
    """A checkpoint holds pickled objects other than tensors and plain containers."""


def to_storable(value: Any) -> Any:
    """Numpy arrays → tagged tensors, numpy scalars → Python scalars, containers recursively."""
    if isinstance(value, np.ndarray):
        return {"__numpy__": torch.from_numpy(np.ascontiguousarray(value).copy())}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {key: to_storable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(to_storable(item) for item in value)
    return value


def from_storable(value: Any) -> Any:
    """The inverse of `to_storable`."""
    if isinstance(value, Mapping):
        if set(value) == {"__numpy__"}:
            return value["__numpy__"].numpy()
        return {key: from_storable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(from_storable(item) for item in value)
    return value


def checkpoint_paths(run_dir: Path) -> list[Path]:
    """The run's checkpoints, newest (highest step) first."""
    folder = run_dir / CHECKPOINT_DIR
    if not folder.is_dir():
        return []
    found = [(int(match.group(1)), path) for path in folder.iterdir()
             if (match := _NAME.match(path.name))]
    return [path for _, path in sorted(found, reverse=True)]


def save_checkpoint(run_dir: Path, step: int, payload: Mapping[str, Any], keep: int) -> Path:
    """Write `payload` as the checkpoint of `step` atomically and keep the newest `keep`."""
    folder = run_dir / CHECKPOINT_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"step_{step:09d}.pt"
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "wb") as handle:
        torch.save({"format_version": FORMAT_VERSION, "step": step, **to_storable(payload)},
                   handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    directory = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
    for old in checkpoint_paths(run_dir)[max(keep, 1):]:
        old.unlink()
    return path


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read one checkpoint; `UnsafeCheckpoint` if it carries other pickled objects."""
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        if "weights_only" in str(error) or "Weights only" in str(error):
            raise UnsafeCheckpoint(
                f"{path} holds pickled objects that are not tensors; refusing to load it "
                "(delete it if you did not write it)") from error
        raise
    if not isinstance(raw, dict) or raw.get("format_version") != FORMAT_VERSION:
        version = raw.get("format_version") if isinstance(raw, dict) else None
        raise ValueError(f"{path}: checkpoint format {version}, this version reads "
                         f"{FORMAT_VERSION}")
    result: dict[str, Any] = from_storable(raw)
    return result


def load_latest(run_dir: Path) -> tuple[dict[str, Any], Path]:
    """The newest readable checkpoint, falling back past truncated or corrupt ones."""
    for path in checkpoint_paths(run_dir):
        try:
            return load_checkpoint(path), path
        except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as error:
            if isinstance(error, UnsafeCheckpoint):
                raise
            warnings.warn(f"checkpoint {path.name} is unreadable ({type(error).__name__}: "
                          f"{str(error)[:120]}); falling back to the previous one", stacklevel=2)
    raise NoCheckpoint(f"{run_dir} holds no readable checkpoint in {CHECKPOINT_DIR}/; "
                       "start a new run with another --run-dir (or delete "
                       f"{run_dir / CHECKPOINT_DIR} first)")
