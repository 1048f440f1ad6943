"""Where policy learning's wall time goes: milliseconds per policy step for each part of a step.

The loop times each part it runs (`measure`), the agent reports the seconds its FN-VAE updates
took on their own thread (which overlap the rest, so they do not add to the step), and each
`report` gives `perf/ms_per_step/<part>` over the steps since the last one. They go into
metrics.jsonl with the loss rows (every `--log-every` steps); `python -m
pixel_fans.bench.train_speed` prints them as a table.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager

PREFIX = "perf/ms_per_step/"


class PartTimes:
    """Seconds per part since the last `report`, and the policy steps they cover."""

    def __init__(self) -> None:
        self._seconds: defaultdict[str, float] = defaultdict(float)
        self._steps = 0
        self._started = time.perf_counter()

    @contextmanager
    def measure(self, part: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self._seconds[part] += time.perf_counter() - start

    def add(self, part: str, seconds: float) -> None:
        self._seconds[part] += seconds

    def step(self) -> None:
        self._steps += 1

    def report(self) -> dict[str, float]:
        """`perf/ms_per_step/<part>` and `.../total` (the wall time of a step, all parts and
        what no part covers) since the last report; then starts over."""
        now = time.perf_counter()
        if not self._steps:
            return {}
        values = {PREFIX + part: 1000 * seconds / self._steps
                  for part, seconds in sorted(self._seconds.items())}
        values[PREFIX + "total"] = 1000 * (now - self._started) / self._steps
        self._seconds.clear()
        self._steps, self._started = 0, now
        return values
