"""One training process per run folder: an OS file lock on RUN_DIR/.lock, held for the run's life.

`fcntl.flock` is released by the kernel whenever the holding process ends, however it ends
(exit, exception, SIGKILL, a crash), so a lock left by a killed run is never stale: the next run
takes it at once. The file holds the holder's pid, so that a refused start can name it. POSIX
only (Linux, macOS), as the rest of the project.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

LOCK_FILE = ".lock"


class RunFolderBusy(RuntimeError):
    """Another process holds the run folder (the message names it)."""


def check_not_busy(run_dir: Path) -> None:
    """`RunFolderBusy` where another process holds `run_dir` now (creates nothing): so that a
    start on a running folder is told so, not that the folder holds a run to resume."""
    if (run_dir / LOCK_FILE).is_file():
        RunFolderLock(run_dir).release()


class RunFolderLock:
    """The held lock of one run folder; `release()` (or the process's end) frees it."""

    def __init__(self, run_dir: Path) -> None:
        """Create the folder if need be and take its lock, or raise `RunFolderBusy`."""
        run_dir.mkdir(parents=True, exist_ok=True)
        self.path = run_dir / LOCK_FILE
        self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(self._fd)
            self._fd = None
            raise RunFolderBusy(
                f"{run_dir} is in use by another training process (pid {holder}); wait for it "
                "to end, or pick another --run-dir") from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None
