"""What a run was made with: RUN_DIR/provenance.jsonl, one line per start (new or resumed).

Each line holds the command line (None when `run()` was called from Python), the time, the
Python and platform, the git commit of the checkout the package was imported from (and whether
its tracked files had uncommitted changes; None outside a git checkout) and the versions of the
packages a result depends on. Appended, never rewritten, so a resumed run keeps its history.
"""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import pixel_fans

PROVENANCE_FILE = "provenance.jsonl"
PACKAGES = ("pixel_fans", "torch", "numpy", "gymnasium", "mujoco", "metaworld", "pybullet",
            "robosuite", "rerun-sdk", "opencv-python-headless", "scipy")
"""Distributions whose version is recorded (absent ones are left out)."""
GIT_TIMEOUT_S = 10


def git_state(folder: Path) -> dict[str, Any] | None:
    """`{"commit": sha, "dirty": bool}` of the git checkout holding `folder`, else None."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True,
                              text=True, check=True, timeout=GIT_TIMEOUT_S).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty}


def package_versions() -> dict[str, str]:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return versions


def provenance(command: Sequence[str] | None, resumed: bool) -> dict[str, Any]:
    """One provenance record (see the module docstring)."""
    return {
        "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "resumed": resumed,
        "command": list(command) if command is not None else None,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "git": git_state(Path(pixel_fans.__file__).resolve().parent),
        "packages": package_versions(),
    }


def record_provenance(run_dir: Path, command: Sequence[str] | None, resumed: bool) -> None:
    """Append this start's record to RUN_DIR/provenance.jsonl."""
    with open(run_dir / PROVENANCE_FILE, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(provenance(command, resumed), sort_keys=True) + "\n")


def read_provenance(run_dir: Path) -> list[dict[str, Any]]:
    """Every start's record, oldest first (empty for a run made before they were written)."""
    path = run_dir / PROVENANCE_FILE
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
