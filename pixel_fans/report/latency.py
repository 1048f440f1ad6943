"""Adaptation latency: how soon after a change the inferred θ holds the new value.

Read from a run's theta_trace.csv (the newest evaluation's steps: the true factor and the
best-matching inferred dimension mapped onto its units, `run.evaluation.write_theta_trace`).
The change kind is read off the truth: a factor that moves at most steps changes continuously;
one that moves only where an episode starts changes across episodes; else within episodes.

* Discrete change (across or within episodes): for each change, the steps from the change
  until the fitted θ is first within `TOLERANCE` of the factor's range of the new value, while
  that value lasts; a change never reached counts as not reached. Across episodes, also the
  episodes: 0 where the new episode's mean fitted θ is within tolerance, 1 where only the next
  episode's is, … (the issue's unit; the inferred θ usually settles inside the episode, which
  the steps resolve).
* Continuous change: the lag, in steps, at which the fitted θ best matches the truth (the
  largest correlation of fit(t) with true(t − lag), lags 0 to `MAX_LAG`, within episodes).

The tolerance is 10% of the factor's range over the trace, not of the new value itself: a value
near zero would otherwise allow no error at all.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from dataclasses import dataclass

import numpy as np

TOLERANCE = 0.1
"""Of the factor's range over the trace."""
MAX_LAG = 50
"""The longest lag searched for continuous change (steps)."""


@dataclass(frozen=True)
class Latency:
    """One factor's latency in one run."""

    factor: str
    kind: str
    """`across_episode`, `within_episode` or `continuous`."""
    changes: int
    """Changes in the trace (continuous: the steps)."""
    reached: int
    """Changes after which the fit came within tolerance (continuous: the same as changes)."""
    steps: float
    """Median steps to within tolerance over the changes reached (continuous: the best lag);
    nan where none was reached."""
    episodes: float | None
    """Across episodes: the median episodes to within tolerance; else None."""


def read_trace(text: str) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Episode per row and, per factor, (truth, fit)."""
    rows = list(csv.DictReader(io.StringIO(text)))
    episode = np.array([int(row["episode"]) for row in rows])
    factors = sorted({key.split("/", 1)[1] for key in rows[0] if key.startswith("true/")}
                     ) if rows else []
    return episode, {name: (np.array([float(row[f"true/{name}"]) for row in rows]),
                            np.array([float(row[f"fit/{name}"]) for row in rows]))
                     for name in factors}


def change_kind(episode: np.ndarray, truth: np.ndarray) -> str:
    moved = np.flatnonzero(np.diff(truth) != 0) + 1
    if len(moved) > 0.5 * len(truth):
        return "continuous"
    starts = set(np.flatnonzero(np.diff(episode) != 0) + 1)
    return "across_episode" if set(moved) <= starts else "within_episode"


def factor_latency(name: str, episode: np.ndarray, truth: np.ndarray, fit: np.ndarray
                   ) -> Latency:
    """The latency of one factor (see the module docstring)."""
    kind = change_kind(episode, truth)
    tolerance = TOLERANCE * float(np.ptp(truth))
    if kind == "continuous":
        return Latency(name, kind, len(truth), len(truth), float(_best_lag(episode, truth, fit)),
                       None)
    changes = list(np.flatnonzero(np.diff(truth) != 0) + 1)
    ends = [*changes[1:], len(truth)]
    steps = []
    for start, end in zip(changes, ends, strict=True):
        close = np.flatnonzero(np.abs(fit[start:end] - truth[start:end]) <= tolerance)
        if close.size:
            steps.append(int(close[0]))
    episodes = None
    if kind == "across_episode":
        episodes = _episodes_to_reach(episode, truth, fit, tolerance)
    return Latency(name, kind, len(changes), len(steps),
                   float(statistics.median(steps)) if steps else math.nan, episodes)


def _episodes_to_reach(episode: np.ndarray, truth: np.ndarray, fit: np.ndarray,
                       tolerance: float) -> float:
    """The median over changes of the episodes until one whose mean fit is within tolerance of
    the new value (nan where none is)."""
    numbers = sorted(set(episode.tolist()))
    means = {e: (float(truth[episode == e][0]), float(fit[episode == e].mean()))
             for e in numbers}
    found = []
    for index, number in enumerate(numbers[1:], 1):
        value = means[number][0]
        if value == means[numbers[index - 1]][0]:
            continue
        for later, following in enumerate(numbers[index:]):
            if means[following][0] != value:
                break
            if abs(means[following][1] - value) <= tolerance:
                found.append(later)
                break
    return float(statistics.median(found)) if found else math.nan


def _best_lag(episode: np.ndarray, truth: np.ndarray, fit: np.ndarray) -> int:
    scores = []
    for lag in range(min(MAX_LAG, len(truth) // 4) + 1):
        same = episode[lag:] == episode[:len(episode) - lag]
        x, y = fit[lag:][same], truth[:len(truth) - lag][same]
        scores.append(np.corrcoef(x, y)[0, 1] if len(x) > 2 and np.ptp(x) and np.ptp(y)
                      else -np.inf)
    return int(np.argmax(scores))


def trace_latencies(text: str) -> list[Latency]:
    """Every factor's latency in one run's theta_trace.csv."""
    episode, factors = read_trace(text)
    return [factor_latency(name, episode, truth, fit) for name, (truth, fit) in factors.items()]
