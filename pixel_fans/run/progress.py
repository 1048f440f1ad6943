"""Progress: of a phase of the run (`PhaseProgress`: count, rate, ETA), and of the agent where
success is sparse (`GoalDistances`).

Sawyer-Peg's reward and success are 0 until the peg is in the hole, so a run that has not scored
yet shows nothing; its `info["peg_to_goal"]` (and Sawyer-Reaching's `hand_to_goal`) says how near
it came. `GoalDistances` keeps, per episode, the final and the smallest value of every
`info["<name>_to_goal"]`, for `train/<name>_to_goal_final` / `_min` in metrics.jsonl and Rerun,
and the same under `eval/` averaged over the evaluation's episodes.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import IO, Any

import numpy as np

SUFFIX = "_to_goal"


class GoalDistances:
    """The final and smallest `*_to_goal` distance of the episode so far, per key."""

    def __init__(self) -> None:
        self.final: dict[str, float] = {}
        self.least: dict[str, float] = {}

    def update(self, info: Mapping[str, Any]) -> None:
        """Read one step's info (the info returned by `step`)."""
        for key, value in info.items():
            if key.endswith(SUFFIX):
                distance = float(value)
                self.final[key] = distance
                self.least[key] = min(self.least.get(key, distance), distance)

    def metrics(self, prefix: str) -> dict[str, float]:
        """`{prefix}/<key>_final` and `{prefix}/<key>_min` of the episode."""
        out = {f"{prefix}/{key}_final": value for key, value in self.final.items()}
        out.update({f"{prefix}/{key}_min": value for key, value in self.least.items()})
        return out

    def reset(self) -> None:
        """Start the next episode."""
        self.final.clear()
        self.least.clear()


def mean_metrics(episodes: list[dict[str, float]]) -> dict[str, float]:
    """Per key, the mean over episodes of `GoalDistances.metrics` rows."""
    keys = {key for row in episodes for key in row}
    return {key: float(np.mean([row[key] for row in episodes if key in row])) for key in keys}


class PhaseProgress:
    """One phase's progress on a stream (stderr): count, rate and ETA.

    On a terminal one line is rewritten in place at most every `refresh_s`; elsewhere (a log
    file, CI) a line is printed at the start, at every tenth of the phase, at least every
    `quiet_s` while it advances, and at the end. With
    no stream it shows nothing (tools that run a phase without a run's logger).
    """

    def __init__(self, label: str, total: int, unit: str, stream: IO[str] | None,
                 refresh_s: float = 0.5, quiet_s: float = 30.0) -> None:
        self.label, self.total, self.unit, self.stream = label, max(total, 1), unit, stream
        self.done = 0
        self.interactive = bool(getattr(stream, "isatty", lambda: False)())
        self.refresh_s, self.quiet_s = refresh_s, quiet_s
        self._start = self._last_draw = time.perf_counter()
        self._next_tenth = 1
        self._draw(force=True)

    def advance(self, count: int = 1) -> None:
        self.done = min(self.done + count, self.total)
        if self.interactive:
            self._draw(force=self.done == self.total)
        elif self.done * 10 >= self._next_tenth * self.total:
            self._next_tenth = self.done * 10 // self.total + 1
            self._draw(force=True)
        elif time.perf_counter() - self._last_draw >= self.quiet_s:
            self._draw(force=True)

    def close(self) -> None:
        """End the phase's line (a terminal's rewritten line gets its newline)."""
        if self.interactive and self.stream is not None:
            self._draw(force=True)
            print(file=self.stream, flush=True)

    def line(self) -> str:
        elapsed = time.perf_counter() - self._start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        shown = [f"{self.label} {self.done}/{self.total} {self.unit}",
                 f"{100 * self.done // self.total}%"]
        if self.done:
            shown.append(f"{rate:.3g} {self.unit}/s")
            shown.append(f"ETA {format_duration((self.total - self.done) / rate)}"
                         if self.done < self.total else f"took {format_duration(elapsed)}")
        return " | ".join(shown)

    def _draw(self, force: bool) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        if not force and now - self._last_draw < self.refresh_s:
            return
        self._last_draw = now
        if self.interactive:
            print("\r" + self.line().ljust(79), end="", file=self.stream, flush=True)
        else:
            print(self.line(), file=self.stream, flush=True)


def format_duration(seconds: float) -> str:
    """`1:05:09`, `4:07` or `0:09` from seconds."""
    total = round(max(seconds, 0.0))
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"
