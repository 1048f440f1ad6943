"""What a run folder may hold before a run writes to it or trusts what it reads there.

A run writes, reads and deletes only regular files inside its own folder, so a symbolic link
anywhere inside is refused (`check_contained`): followed, it would send new checkpoints, appended
metrics or pruning to files elsewhere. A new run starts only in a folder that is absent, empty,
or left by a start of this project that ended before its first checkpoint (its own config.json,
no checkpoints); any other content is the user's and is refused, not overwritten
(`check_fresh`). The folder itself may be a symbolic link (a runs/ folder on a larger disk).
"""

from __future__ import annotations

import os
from pathlib import Path

from pixel_fans.run.checkpoint import CHECKPOINT_DIR
from pixel_fans.run.config import TrainConfig
from pixel_fans.run.lock import LOCK_FILE

CONFIG_FILE = "config.json"
SHOWN = 3
"""Entries a refusal names."""


class FolderRefused(ValueError):
    """The folder holds what a run must not follow or overwrite (the message says what)."""


def check_contained(run_dir: Path) -> None:
    """`FolderRefused` where anything inside `run_dir` is a symbolic link."""
    if not run_dir.is_dir():
        return
    for root, folders, files in os.walk(run_dir):  # does not descend into linked folders
        for name in sorted(folders + files):
            path = Path(root) / name
            if path.is_symlink():
                raise FolderRefused(
                    f"{path} is a symbolic link: a run writes only regular files inside its "
                    "folder; replace the link by what it points to, or pick another --run-dir")


def check_fresh(run_dir: Path) -> None:
    """`FolderRefused` unless a new run may start in `run_dir` (see the module docstring)."""
    if not run_dir.exists():
        return
    if not run_dir.is_dir():
        raise FolderRefused(f"--run-dir {run_dir} is a file, not a folder; pick another "
                            "--run-dir")
    entries = sorted(entry.name for entry in run_dir.iterdir() if entry.name != LOCK_FILE)
    if not entries or _is_unfinished_start(run_dir):
        return
    shown = ", ".join(entries[:SHOWN]) + (f" and {len(entries) - SHOWN} more"
                                           if len(entries) > SHOWN else "")
    raise FolderRefused(f"{run_dir} is not empty ({shown}) and holds no pixel_fans run; "
                        "nothing there is overwritten: pick an empty or new --run-dir")


def _is_unfinished_start(run_dir: Path) -> bool:
    """A start of this project that ended before its first checkpoint: a config.json that reads
    as a `TrainConfig`, and nothing in checkpoints/."""
    try:
        TrainConfig.from_json((run_dir / CONFIG_FILE).read_text())
    except (OSError, UnicodeDecodeError, TypeError, ValueError):
        return False
    checkpoints = run_dir / CHECKPOINT_DIR
    return not checkpoints.exists() or not any(checkpoints.iterdir())
