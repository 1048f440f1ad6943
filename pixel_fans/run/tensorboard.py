"""The optional TensorBoard sink (`--tensorboard`): every metric row as scalars in
RUN_DIR/tensorboard, at its env step, for `tensorboard --logdir RUN_DIR`.

torch's `SummaryWriter` needs the `tensorboard` package (`pip install 'pixel_fans[tensorboard]'`);
`check_available` says so in one line before a run starts. The learned graph goes in as text;
the step views (frames, θ) stay Rerun's. A resumed run appends new event files to the folder,
which TensorBoard reads as one run.
"""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pixel_fans.agent import Percept

TENSORBOARD_DIR = "tensorboard"


class TensorBoardUnavailable(RuntimeError):
    """--tensorboard without the tensorboard package."""


def check_available() -> None:
    if importlib.util.find_spec("tensorboard") is None:
        raise TensorBoardUnavailable(
            "--tensorboard needs the tensorboard package: pip install 'pixel_fans[tensorboard]' "
            "(or run without --tensorboard: metrics.jsonl and Rerun hold the same scalars)")


class TensorBoardSink:
    """A `run.logger.Sink` writing scalars (and the graph as text) to RUN_DIR/tensorboard."""

    recording_id: str | None = None

    def __init__(self, run_dir: Path) -> None:
        check_available()
        from torch.utils.tensorboard import SummaryWriter

        self.folder = run_dir / TENSORBOARD_DIR
        self.writer = SummaryWriter(log_dir=str(self.folder))
        self.step = 0

    def set_time(self, step: int, episode: int) -> None:
        self.step = step

    def log_scalars(self, values: Mapping[str, float]) -> None:
        for key, value in values.items():
            self.writer.add_scalar(key, float(value), self.step)

    def log_graph(self, graph: Mapping[str, Any]) -> None:
        shown = {key: graph[key] for key in ("s_min", "theta_min") if key in graph}
        self.writer.add_text("graph", f"```\n{json.dumps(shown)}\n```", self.step)

    def log_step(self, obs: np.ndarray, action: np.ndarray, percept: Percept,
                 info: dict[str, Any]) -> None:
        """Nothing: frames and θ views are Rerun's."""

    def log_theta(self, percept: Percept, info: dict[str, Any]) -> None:
        """Nothing: θ against the truth is Rerun's view."""

    def close(self) -> None:
        self.writer.close()
