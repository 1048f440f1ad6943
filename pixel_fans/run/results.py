"""A finished run's results as the repository keeps them: `results/<sweep>/<run>/`.

A run folder holds checkpoints, a recording and a replay: megabytes to gigabytes, never
committed. What a table, a learning curve or an adaptation latency needs is a few kilobytes
(`RESULT_FILES`): the config (what ran), the metrics (every evaluation, the final row), the
command, commit and packages of each start, the training time, the learned graph and the
newest evaluation's θ per step. `python -m pixel_fans.sweep` copies them
out of each run folder it finished; `python -m pixel_fans.report` reads nothing else, so runs
from different days and machines add up in one folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pixel_fans.run.evaluation import THETA_TRACE

WALL_TIME = "wall_time.jsonl"
"""A line per training process a sweep ran over the run folder: its seconds, and the CPUs and
GPUs it held (`sweep.schedule.execute_run`)."""
RESULT_FILES = ("config.json", "metrics.jsonl", "provenance.jsonl", WALL_TIME, "graph.json",
                THETA_TRACE)
"""What a result folder keeps of a run folder (each where the run has it)."""


def run_name(task: str, method: str, seed: int, point: tuple[tuple[str, str], ...] = ()) -> str:
    """A sweep's name of a run: `<task>-<method>-s<seed>`, then `-<path>=<value>` per grid key
    (`:` and `/` of a `gym:` id become `_`)."""
    return "-".join([task_slug(task), method, f"s{seed}",
                     *(f"{path}={value}" for path, value in point)])


def task_slug(task: str) -> str:
    return task.replace(":", "_").replace("/", "_")


def final_row(metrics_text: str) -> dict[str, Any] | None:
    """The run's final row (`final/…` metrics), the last line of its metrics.jsonl; None while
    the run has not finished (also while a finished run is trained on: rows follow it)."""
    lines = metrics_text.splitlines()
    last = json.loads(lines[-1]) if lines else {}
    return last if any(key.startswith("final/") for key in last) else None


def read_result_files(run_dir: Path) -> dict[str, str]:
    """The `RESULT_FILES` `run_dir` holds, by name, as text."""
    return {name: (run_dir / name).read_text() for name in RESULT_FILES
            if (run_dir / name).is_file()}


def write_result_files(result_dir: Path, files: dict[str, str]) -> None:
    """`files` (from `read_result_files`) into `result_dir`, replacing what it held; config.json
    last, so that a folder cut short by a crash reads as unfinished."""
    result_dir.mkdir(parents=True, exist_ok=True)
    for name in RESULT_FILES:
        if name != "config.json":
            (result_dir / name).unlink(missing_ok=True)
    for name, text in sorted(files.items(), key=lambda item: item[0] == "config.json"):
        (result_dir / name).write_text(text)


@dataclass(frozen=True)
class RunResult:
    """One finished run, read from its result folder."""

    name: str
    """The folder's name (`<task>-<method>-s<seed>[-<grid point>]`)."""
    config: dict[str, Any]
    """config.json as saved (sections `env`, `run`, ...)."""
    evaluations: dict[int, float]
    """`eval/return` by policy step."""
    final: dict[str, Any]
    """The final row."""
    theta_trace: str | None
    """The theta_trace.csv text, where the run has one."""
    cpu_hours: float
    """Its training processes' wall time × the CPUs each held (0 for a run no sweep timed)."""
    commits: tuple[str, ...]
    """The git commit of each start (provenance.jsonl; `unknown` outside a checkout)."""

    @property
    def task(self) -> str:
        return str(self.config["env"]["task"])

    @property
    def method(self) -> str:
        return str(self.config["method"])

    @property
    def seed(self) -> int:
        return int(self.config["run"]["seed"])

    @property
    def pixels(self) -> bool:
        return bool(self.config["env"]["pixels"])

    @property
    def total_steps(self) -> int:
        return int(self.config["run"]["total_steps"])


def load_result(result_dir: Path) -> RunResult | None:
    """The finished run in `result_dir`; None where it holds none (or an unfinished one)."""
    config, metrics = result_dir / "config.json", result_dir / "metrics.jsonl"
    if not (config.is_file() and metrics.is_file()):
        return None
    text = metrics.read_text()
    final = final_row(text)
    if final is None:
        return None
    evaluations: dict[int, float] = {}
    for line in text.splitlines():
        row = json.loads(line)
        if "eval/return" in row:
            evaluations[int(row["step"])] = float(row["eval/return"])
    trace, wall, starts = (result_dir / name for name in (THETA_TRACE, WALL_TIME,
                                                          "provenance.jsonl"))
    spent = [json.loads(line) for line in wall.read_text().splitlines()] if wall.is_file() else []
    records = [json.loads(line) for line in starts.read_text().splitlines()
               ] if starts.is_file() else []
    return RunResult(result_dir.name, json.loads(config.read_text()), evaluations, final,
                     trace.read_text() if trace.is_file() else None,
                     sum(row["seconds"] * row["cpus"] for row in spent) / 3600,
                     tuple(str((row.get("git") or {}).get("commit") or "unknown")
                           for row in records))


def load_results(folders: list[Path]) -> list[RunResult]:
    """Every finished run in `folders` (each a result folder or a folder of them), by name."""
    found: dict[str, RunResult] = {}
    for folder in folders:
        candidates = [folder] if (folder / "config.json").is_file() else sorted(
            path for path in folder.iterdir() if path.is_dir())
        for candidate in candidates:
            result = load_result(candidate)
            if result is not None:
                found.setdefault(f"{candidate.parent.name}/{result.name}", result)
    return [found[key] for key in sorted(found)]
