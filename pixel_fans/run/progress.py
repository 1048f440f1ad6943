"""A dense view of progress beside a sparse success: the goal distances a task reports.

Sawyer-Peg's reward and success are 0 until the peg is in the hole, so a run that has not scored
yet shows nothing; its `info["peg_to_goal"]` (and Sawyer-Reaching's `hand_to_goal`) says how near
it came. `GoalDistances` keeps, per episode, the final and the smallest value of every
`info["<name>_to_goal"]`, for `train/<name>_to_goal_final` / `_min` in metrics.jsonl and Rerun,
and the same under `eval/` averaged over the evaluation's episodes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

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
