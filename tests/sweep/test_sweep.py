"""`python -m pixel_fans.sweep` on a real local Ray, and `python -m pixel_fans.report` on what it
wrote: a tiny sweep (debug preset, 2 tasks × 2 methods × 1 seed) with one run killed mid-way,
rerun (it resumes), rerun again (nothing starts), and reported twice (the same bytes)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pixel_fans.run.results import final_row, load_result

TASKS = ("half_cheetah_wind_aep", "synthetic_fnmdp")
KILLED = "half_cheetah_wind_aep-sac-s0"
TIMEOUT_S = 300


def sweep_command(out: Path, runs: Path) -> list[str]:
    return [sys.executable, "-m", "pixel_fans.sweep", "--tasks", ",".join(TASKS),
            "--methods", "fans,sac", "--seeds", "1", "--preset", "debug", "--out", str(out),
            "--runs", str(runs), "--", "--symbolic", "--total-steps", "300",
            "--eval-episodes", "3"]


def kill_when_checkpointed(run_dir: Path, process: subprocess.Popen) -> None:
    """SIGKILL the training process of `run_dir` once it wrote a checkpoint and before it
    finished (a crash mid-way)."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline and process.poll() is None:
        lock, index = run_dir / ".lock", run_dir / "checkpoints" / "index.json"
        if index.is_file() and lock.is_file() and (pid := lock.read_text().strip()):
            os.kill(int(pid), signal.SIGKILL)
            return
        time.sleep(0.02)
    pytest.fail(f"{run_dir} never held a checkpoint while the sweep ran")


def starts(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "provenance.jsonl").read_text().splitlines()]


def test_a_sweep_resumes_what_was_killed_skips_what_finished_and_reports(tmp_path: Path) -> None:
    out, runs = tmp_path / "results" / "tiny", tmp_path / "runs"
    command = sweep_command(out, runs)
    with subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True) as first:
        kill_when_checkpointed(runs / KILLED, first)
        stdout, stderr = first.communicate(timeout=TIMEOUT_S)
    assert first.returncode == 3, stderr
    assert f"{KILLED} failed" in stdout and f"1 of 4 runs failed ({KILLED})" in stderr
    assert final_row((runs / KILLED / "metrics.jsonl").read_text()) is None  # killed mid-way
    assert not (out / KILLED).exists()
    finished = sorted(path.name for path in out.iterdir())
    assert len(finished) == 3

    second = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True,
                            timeout=TIMEOUT_S)
    assert second.returncode == 0, second.stderr
    assert "4 runs, 3 already in" in second.stdout and "1 to train" in second.stdout
    assert [start["resumed"] for start in starts(runs / KILLED)] == [False, True]
    assert len((runs / KILLED / "wall_time.jsonl").read_text().splitlines()) == 2  # both timed
    for name in finished:  # the finished runs were not started again
        assert len(starts(runs / name)) == 1

    third = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True,
                           timeout=TIMEOUT_S)
    assert third.returncode == 0, third.stderr
    assert "4 already in" in third.stdout and "0 to train" in third.stdout
    results = {path.name: load_result(path) for path in out.iterdir()}
    assert len(results) == 4 and all(result is not None for result in results.values())
    for name, result in results.items():
        assert result is not None and result.total_steps == 300 and result.cpu_hours > 0
        files = {path.name for path in (out / name).iterdir()}
        assert {"config.json", "metrics.jsonl", "provenance.jsonl", "wall_time.jsonl"} <= files
        assert "checkpoints" not in files and sum(
            path.stat().st_size for path in (out / name).iterdir()) < 200_000
        assert ("graph.json" in files) == (result.method == "fans")
    assert (out / f"{TASKS[0]}-fans-s0" / "theta_trace.csv").is_file()

    report = tmp_path / "report"
    written = []
    for _ in range(2):
        made = subprocess.run([sys.executable, "-m", "pixel_fans.report", str(out), "--out",
                               str(report)], cwd=tmp_path, capture_output=True, text=True,
                              timeout=TIMEOUT_S)
        assert made.returncode == 0, made.stderr
        written.append((report / "report.md").read_bytes())
    assert written[0] == written[1]
    text = written[0].decode()
    for task in TASKS:
        assert f"| {task} | 300 | 1 |" in text
    assert "| half_cheetah_wind_aep | wind | across-episode |" in text
    assert len((report / "final_returns.csv").read_text().splitlines()) == 5
    assert (report / "curves.png").stat().st_size > 10_000


def test_sigterm_to_a_sweep_stops_its_runs_with_checkpoints(tmp_path: Path) -> None:
    out, runs = tmp_path / "results", tmp_path / "runs"
    command = [sys.executable, "-m", "pixel_fans.sweep", "--tasks", TASKS[0], "--methods", "sac",
               "--seeds", "1", "--preset", "debug", "--out", str(out), "--runs", str(runs),
               "--", "--symbolic", "--total-steps", "5000"]
    run_dir = runs / f"{TASKS[0]}-sac-s0"
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as sweep:
        deadline = time.monotonic() + TIMEOUT_S
        while not (run_dir / ".lock").is_file() or not (run_dir / "checkpoints").is_dir():
            assert time.monotonic() < deadline and sweep.poll() is None
            time.sleep(0.05)
        sweep.send_signal(signal.SIGTERM)
        _, stderr = sweep.communicate(timeout=TIMEOUT_S)
    assert sweep.returncode == 143
    assert "SIGTERM: the running runs wrote checkpoints; rerun the same command" in stderr
    assert "SIGTERM: checkpoint written at step" in (runs / f"{run_dir.name}.log").read_text()
    assert not out.exists()
