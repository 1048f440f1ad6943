"""One logging interface with several outputs: terminal progress, metrics.jsonl and a sink.

Every metric row is a JSON object with `step` and namespaced keys (`train/episode_return`,
`eval/return`, `loss/<term>`, `sac/<name>`, `perf/steps_per_s`), appended and flushed line by
line so that a crash loses nothing already logged and the file is never rewritten. Logging never
decides whether checkpoints are written.

A `Sink` is whatever else records the run; the Rerun recording (`viz/model_views.py`'s
`RerunSink`) is one, handed in by the entry point, so the run layer never imports viz.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np

from pixel_fans.agent import Percept
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE
from pixel_fans.run.progress import PhaseProgress, format_duration

METRICS_FILE = "metrics.jsonl"


class Sink(Protocol):
    """A recorder of the run beside metrics.jsonl (times: env steps and episodes)."""

    recording_id: str | None
    """What a resumed run passes back to continue the same recording (None: nothing to)."""

    def set_time(self, step: int, episode: int) -> None: ...

    def log_scalars(self, values: Mapping[str, float]) -> None: ...

    def log_graph(self, graph: Mapping[str, Any]) -> None: ...

    def log_step(self, obs: np.ndarray, action: np.ndarray, percept: Percept,
                 info: dict[str, Any]) -> None:
        """The step's pictures and θ: o_t, its reconstruction, the prediction of o_{t+1}."""

    def log_theta(self, percept: Percept, info: dict[str, Any]) -> None:
        """The inferred θ of a percept against the true factors (`info["theta"]`)."""

    def close(self) -> None: ...


class FanOut:
    """Several sinks as one, in order (the first with a recording id gives it)."""

    def __init__(self, sinks: list[Sink]) -> None:
        self.sinks = sinks
        self.recording_id = next((sink.recording_id for sink in sinks if sink.recording_id),
                                 None)

    def set_time(self, step: int, episode: int) -> None:
        for sink in self.sinks:
            sink.set_time(step, episode)

    def log_scalars(self, values: Mapping[str, float]) -> None:
        for sink in self.sinks:
            sink.log_scalars(values)

    def log_graph(self, graph: Mapping[str, Any]) -> None:
        for sink in self.sinks:
            sink.log_graph(graph)

    def log_step(self, obs: np.ndarray, action: np.ndarray, percept: Percept,
                 info: dict[str, Any]) -> None:
        for sink in self.sinks:
            sink.log_step(obs, action, percept, info)

    def log_theta(self, percept: Percept, info: dict[str, Any]) -> None:
        for sink in self.sinks:
            sink.log_theta(percept, info)

    def close(self) -> None:
        for sink in self.sinks:
            sink.close()


def combined(sinks: list[Sink | None]) -> Sink | None:
    """The given sinks as one: None when there are none, the sink itself when one."""
    present = [sink for sink in sinks if sink is not None]
    return FanOut(present) if len(present) > 1 else next(iter(present), None)


SinkFactory = Callable[[Any, EnvSpec, Path, FNVAE | None, str | None], Sink | None]
"""(the run's `TrainConfig`, spec, run dir, model, the recording id to continue) → the run's
sink, or None where its flags ask for none."""


class RunLogger:
    """Writes metric rows to RUN_DIR/metrics.jsonl, a progress line, and an optional sink."""

    def __init__(self, run_dir: Path, total_steps: int, sink: Sink | None = None,
                 stream: IO[str] | None = None, append: bool = True) -> None:
        """`append`: continue metrics.jsonl (a resumed run); False starts it anew (a new run,
        over what a start that never reached its first checkpoint left)."""
        self.total_steps = total_steps
        self.sink = sink
        self._stream = stream if stream is not None else sys.stderr
        path = run_dir / METRICS_FILE
        self._file = open(path, "a" if append else "w", encoding="utf-8")  # noqa: SIM115
        if _ends_mid_line(path):
            # A crash cut the last row short: keep it as it is and start the next on a new line,
            # so the rows appended by a resumed run stay readable.
            self._file.write("\n")
            self._file.flush()
        self._last_time = time.perf_counter()
        self._last_step: int | None = None
        self._latest: dict[str, float] = {}

    def log(self, step: int, values: Mapping[str, float], episode: int = 0) -> None:
        """Append one metric row (non-finite values are written as null); the sink gets it at
        (`step`, `episode`)."""
        row: dict[str, Any] = {"step": step}
        for key, value in values.items():
            number = float(value)
            row[key] = number if math.isfinite(number) else None
        self._file.write(json.dumps(row, sort_keys=True) + "\n")
        self._file.flush()
        self._latest.update({k: v for k, v in row.items() if k != "step" and v is not None})
        if self.sink is not None:
            self.sink.set_time(step, episode)
            self.sink.log_scalars({k: v for k, v in row.items() if k != "step" and v is not None})

    def log_graph(self, step: int, episode: int, graph: Mapping[str, Any]) -> None:
        """The learned graph (graph.json's content), to the sink."""
        if self.sink is not None:
            self.sink.set_time(step, episode)
            self.sink.log_graph(graph)

    def log_step(self, step: int, episode: int, obs: np.ndarray, action: np.ndarray,
                 percept: Percept, info: dict[str, Any]) -> None:
        """One step's views (`Sink.log_step`), to the sink."""
        if self.sink is not None:
            self.sink.set_time(step, episode)
            self.sink.log_step(obs, action, percept, info)

    def log_theta(self, step: int, episode: int, percept: Percept,
                  info: dict[str, Any]) -> None:
        """The inferred θ against the truth (`Sink.log_theta`), to the sink."""
        if self.sink is not None:
            self.sink.set_time(step, episode)
            self.sink.log_theta(percept, info)

    @property
    def recording_id(self) -> str | None:
        return self.sink.recording_id if self.sink is not None else None

    def steps_per_second(self, step: int) -> float:
        """Env steps per second since the previous call (wall clock; kept out of metrics)."""
        now = time.perf_counter()
        rate = 0.0
        if self._last_step is not None and now > self._last_time:
            rate = (step - self._last_step) / (now - self._last_time)
        self._last_time, self._last_step = now, step
        return rate

    def progress(self, step: int, phase: str) -> None:
        """One progress line: step, steps/s, ETA, the latest return, success and losses."""
        rate = self.steps_per_second(step)
        if self.sink is not None:
            self.sink.log_scalars({"perf/steps_per_s": rate})
        shown = [f"{phase} {step}/{self.total_steps}", f"{rate:.0f} steps/s"]
        if rate > 0 and step < self.total_steps:
            shown.append(f"ETA {format_duration((self.total_steps - step) / rate)}")
        for key in ("train/episode_return", "train/success", "eval/return", "eval/success"):
            if key in self._latest:
                label = key.split("/", 1)[1].replace("episode_", "")
                label += "(eval)" if key.startswith("eval") else ""
                shown.append(f"{label} {self._latest[key]:.3g}")
        losses = [f"{k[5:]} {v:.3g}" for k, v in self._latest.items() if k.startswith("loss/")]
        print(" | ".join(shown + losses[:4]), file=self._stream, flush=True)

    def phase(self, label: str, total: int, unit: str) -> PhaseProgress:
        """A progress display for one phase (initial episodes, model updates, evaluation)."""
        return PhaseProgress(label, total, unit, self._stream)

    def close(self) -> None:
        """Flush and close the metrics file and the sink (idempotent)."""
        if not self._file.closed:
            with contextlib.suppress(OSError):  # a full disk: its rows are lost, the error told
                self._file.close()
        if self.sink is not None:
            self.sink.close()
            self.sink = None


def _ends_mid_line(path: Path) -> bool:
    """Whether the file's last byte is something other than a newline."""
    with open(path, "rb") as handle:
        handle.seek(0, 2)
        if handle.tell() == 0:
            return False
        handle.seek(-1, 2)
        return handle.read(1) != b"\n"
