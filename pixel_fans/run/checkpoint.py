"""Checkpoints: atomic, versioned, pruned to the newest K, loaded without executing pickles.

A checkpoint is one dict (models, optimisers, replay, counters, RNG states, env schedule state)
saved with `torch.save`. Numpy arrays travel as tensors tagged `{"__numpy__": tensor}` so that
`torch.load(weights_only=True)` can read everything back: that loader builds only tensors and plain
containers and refuses any other pickled object, so a tampered file cannot run code.

Writing goes to a temporary file that is flushed, fsync'ed and renamed over the final name, so a
crash mid-write leaves the previous checkpoints intact; `load_latest` skips a truncated or corrupt
newest file with a warning and takes the one before. A write that fails (a full disk) removes its
temporary file and leaves the checkpoints before it as they were.

Each checkpoint carries the `RunIdentity` of the run that wrote it (run id, task, method, config
hash), and `load_latest` skips, with a warning, one whose identity differs from the run's: a
checkpoint copied in from another run is never trusted. checkpoints/index.json names the run id
and the checkpoints this run wrote; pruning deletes only those.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import re
import uuid
import warnings
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT_VERSION = 2
"""2: the FN-VAE holds mask warm-up and masked-input tracking buffers (1 had neither)."""
CHECKPOINT_DIR = "checkpoints"
INDEX_FILE = "index.json"
_NAME = re.compile(r"^step_(\d+)\.pt$")


@dataclass(frozen=True)
class RunIdentity:
    """The run a checkpoint belongs to, stamped into it (`run/restore.py:foreign` compares)."""

    run_id: str
    task: str
    method: str
    config_hash: str
    """`run.config.config_hash` of the run's config (informative: the comparison re-reads the
    checkpoint's own config, so that a field added by a later version changes nothing)."""


ForeignCheck = Callable[[Mapping[str, Any]], "str | None"]
"""Says why a loaded checkpoint is not the run's (None: it is)."""


def run_id_of(run_dir: Path) -> str | None:
    """The run id in checkpoints/index.json; None where there is none (a new run, or one made
    before run ids were written)."""
    try:
        index = json.loads((run_dir / CHECKPOINT_DIR / INDEX_FILE).read_text())
    except (OSError, ValueError):
        return None
    run_id = index.get("run_id") if isinstance(index, dict) else None
    return run_id if isinstance(run_id, str) else None


def new_run_id() -> str:
    return uuid.uuid4().hex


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


def save_checkpoint(run_dir: Path, step: int, payload: Mapping[str, Any], keep: int,
                    identity: RunIdentity) -> Path:
    """Write `payload` as the checkpoint of `step` atomically, stamped with `identity` (whose
    run id names the run's checkpoints in index.json), and keep the newest `keep` of the
    checkpoints this run wrote."""
    folder = run_dir / CHECKPOINT_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"step_{step:09d}.pt"
    index_path = folder / INDEX_FILE
    written = _own_checkpoints(run_dir, identity.run_id)
    write_atomically(path, lambda handle: torch.save(
        {"format_version": FORMAT_VERSION, "step": step, "identity": dataclasses.asdict(identity),
         **to_storable(payload)}, handle))
    written = sorted(set(written) | {path.name}, reverse=True)
    kept, pruned = written[:max(keep, 1)], written[max(keep, 1):]
    index = json.dumps({"run_id": identity.run_id, "checkpoints": kept}, indent=2) + "\n"
    write_atomically(index_path, lambda handle: handle.write(index.encode()))
    for name in pruned:
        (folder / name).unlink(missing_ok=True)
    return path


def _own_checkpoints(run_dir: Path, run_id: str) -> list[str]:
    """The checkpoint names index.json lists for `run_id`: none without an index (a new run, or
    one made before indexes, whose older checkpoints are then never pruned: nothing proves them
    its own)."""
    try:
        index = json.loads((run_dir / CHECKPOINT_DIR / INDEX_FILE).read_text())
        listed = index["checkpoints"] if index.get("run_id") == run_id else []
        return [name for name in listed if isinstance(name, str) and _NAME.match(name)]
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        return []


def write_atomically(path: Path, write: Any) -> None:
    """`write(handle)` into a temporary file renamed over `path` once it is on disk; on any
    failure (a full disk) the temporary file is removed and `path` stays as it was."""
    temporary = path.with_name(path.name + ".tmp")
    try:
        with open(temporary, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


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


def load_latest(run_dir: Path, foreign: ForeignCheck | None = None
                ) -> tuple[dict[str, Any], Path]:
    """The newest readable checkpoint, falling back past truncated or corrupt ones and past
    those `foreign` gives a reason for (another run's: skipped with a warning)."""
    foreign_reason: str | None = None
    for path in checkpoint_paths(run_dir):
        try:
            state = load_checkpoint(path)
        except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as error:
            if isinstance(error, UnsafeCheckpoint):
                raise
            warnings.warn(f"checkpoint {path.name} is unreadable ({type(error).__name__}: "
                          f"{str(error)[:120]}); falling back to the previous one", stacklevel=2)
            continue
        reason = foreign(state) if foreign is not None else None
        if reason is None:
            return state, path
        foreign_reason = foreign_reason or f"{path.name}: {reason}"
        warnings.warn(f"checkpoint {path.name} is not this run's ({reason}); skipped, and "
                      "never pruned", stacklevel=2)
    if foreign_reason is not None:
        raise NoCheckpoint(f"{run_dir} holds no checkpoint of the run its config.json describes "
                           f"({foreign_reason}); use the folder the checkpoints came from, or "
                           "start a new run with another --run-dir")
    raise NoCheckpoint(f"{run_dir} holds no readable checkpoint in {CHECKPOINT_DIR}/; "
                       "start a new run with another --run-dir (or delete "
                       f"{run_dir / CHECKPOINT_DIR} first)")
