"""One logging interface with several outputs: terminal progress, metrics.jsonl, Rerun.

Every metric row is a JSON object with `step` and namespaced keys (`train/episode_return`,
`eval/return`, `loss/<term>`, `sac/<name>`, `perf/steps_per_s`), appended and flushed line by
line so that a crash loses nothing already logged and the file is never rewritten. Logging never
decides whether checkpoints are written.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

METRICS_FILE = "metrics.jsonl"


class RunLogger:
    """Writes metric rows to RUN_DIR/metrics.jsonl, a progress line, and an optional recorder."""

    def __init__(self, run_dir: Path, total_steps: int, recorder: Any | None = None,
                 stream: IO[str] | None = None) -> None:
        self.total_steps = total_steps
        self.recorder = recorder
        self._stream = stream if stream is not None else sys.stderr
        path = run_dir / METRICS_FILE
        self._file = open(path, "a", encoding="utf-8")  # noqa: SIM115
        if _ends_mid_line(path):
            # A crash cut the last row short: keep it as it is and start the next on a new line,
            # so the rows appended by a resumed run stay readable.
            self._file.write("\n")
            self._file.flush()
        self._last_time = time.perf_counter()
        self._last_step: int | None = None
        self._latest: dict[str, float] = {}

    def log(self, step: int, values: Mapping[str, float]) -> None:
        """Append one metric row (non-finite values are written as null)."""
        row: dict[str, Any] = {"step": step}
        for key, value in values.items():
            number = float(value)
            row[key] = number if math.isfinite(number) else None
        self._file.write(json.dumps(row, sort_keys=True) + "\n")
        self._file.flush()
        self._latest.update({k: v for k, v in row.items() if k != "step" and v is not None})
        if self.recorder is not None:
            self.recorder.log_scalars({k: v for k, v in row.items()
                                       if k != "step" and v is not None})

    def steps_per_second(self, step: int) -> float:
        """Env steps per second since the previous call (wall clock; kept out of metrics)."""
        now = time.perf_counter()
        rate = 0.0
        if self._last_step is not None and now > self._last_time:
            rate = (step - self._last_step) / (now - self._last_time)
        self._last_time, self._last_step = now, step
        return rate

    def progress(self, step: int, phase: str) -> None:
        """One progress line: step, steps/s, the latest return, success and losses."""
        rate = self.steps_per_second(step)
        if self.recorder is not None:
            self.recorder.log_scalars({"perf/steps_per_s": rate})
        shown = [f"{phase} {step}/{self.total_steps}", f"{rate:.0f} steps/s"]
        for key in ("train/episode_return", "train/success", "eval/return", "eval/success"):
            if key in self._latest:
                label = key.split("/", 1)[1].replace("episode_", "")
                label += "(eval)" if key.startswith("eval") else ""
                shown.append(f"{label} {self._latest[key]:.3g}")
        losses = [f"{k[5:]} {v:.3g}" for k, v in self._latest.items() if k.startswith("loss/")]
        print(" | ".join(shown + losses[:4]), file=self._stream, flush=True)

    def close(self) -> None:
        """Flush and close the metrics file and the recorder (idempotent)."""
        if not self._file.closed:
            self._file.close()
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None


def _ends_mid_line(path: Path) -> bool:
    """Whether the file's last byte is something other than a newline."""
    with open(path, "rb") as handle:
        handle.seek(0, 2)
        if handle.tell() == 0:
            return False
        handle.seek(-1, 2)
        return handle.read(1) != b"\n"
