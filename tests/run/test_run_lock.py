"""One training process per run folder (`run/lock.py`), on real training processes: a second
start or resume on a held folder is refused at once and the first run's results stay intact; a
killed run's lock is never stale."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pixel_fans.run.checkpoint import load_latest
from pixel_fans.run.lock import RunFolderBusy, RunFolderLock
from pixel_fans.run.provenance import read_provenance

TASK = "half_cheetah_wind_aep"


def _train(run_dir: Path, *flags: str, name: str) -> tuple[subprocess.Popen[bytes], Path]:
    """`python -m pixel_fans.train` with `flags` (a new debug run's task flags unless they
    resume), its stderr in a file."""
    log = run_dir.parent / f"{name}.stderr"
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    task = () if "--resume" in flags else ("--task", TASK, "--symbolic", "--no-rerun")
    with open(log, "wb") as stderr:
        process = subprocess.Popen(
            [sys.executable, "-m", "pixel_fans.train", "--preset", "debug", *task, *flags],
            stdout=subprocess.DEVNULL, stderr=stderr, stdin=subprocess.DEVNULL)
    return process, log


def _wait_for(log: Path, text: str, process: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + 180
    while text not in log.read_text(errors="replace"):
        assert process.poll() is None, log.read_text()
        assert time.monotonic() < deadline, f"never saw {text!r}"
        time.sleep(0.05)


def _refused(run_dir: Path, holder: subprocess.Popen[bytes], *flags: str, name: str) -> None:
    second, log = _train(run_dir, *flags, name=name)
    assert second.wait(timeout=120) == 2
    lines = log.read_text().strip().splitlines()
    assert lines[-1] == (f"pixel_fans.train: error: {run_dir} is in use by another training "
                         f"process (pid {holder.pid}); wait for it to end, or pick another "
                         "--run-dir"), lines


def test_a_second_start_on_a_held_folder_is_refused_and_the_first_run_is_intact(
        tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    first, log = _train(run_dir, "--run-dir", str(run_dir), "--seed", "0",
                        "--init-updates", "60", "--total-steps", "100000", name="first")
    _wait_for(log, "random episodes 0/", first)  # within a second of its start
    _refused(run_dir, first, "--run-dir", str(run_dir), "--seed", "1", name="early")
    _wait_for(log, "train 30/", first)  # after the first checkpoint
    _refused(run_dir, first, "--run-dir", str(run_dir), "--seed", "1", name="late")
    first.send_signal(signal.SIGINT)
    assert first.wait(timeout=120) == 130, log.read_text()
    assert json.loads((run_dir / "config.json").read_text())["run"]["seed"] == 0
    assert len(read_provenance(run_dir)) == 1  # the refused starts wrote nothing
    state, _ = load_latest(run_dir)
    assert state["policy_steps"] >= 30


def test_concurrent_resumes_let_one_through(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    done, log = _train(run_dir, "--run-dir", str(run_dir), name="train")
    assert done.wait(timeout=300) == 0, log.read_text()
    resume = ("--resume", str(run_dir), "--total-steps", "100000")
    first, log = _train(run_dir, *resume, name="resume")
    _wait_for(log, "train ", first)  # restored and training on
    _refused(run_dir, first, *resume, name="resume-again")
    first.send_signal(signal.SIGINT)
    assert first.wait(timeout=120) == 130, log.read_text()
    assert [record["resumed"] for record in read_provenance(run_dir)] == [False, True]


def test_a_killed_runs_lock_is_not_stale(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    first, log = _train(run_dir, "--run-dir", str(run_dir), "--total-steps", "100000",
                        name="killed")
    _wait_for(log, "train 30/", first)
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=60)
    lock = RunFolderLock(run_dir)  # taken at once: the kernel dropped the dead holder's
    with pytest.raises(RunFolderBusy, match="in use by another training process"):
        RunFolderLock(run_dir)  # a second holder, even in one process, is refused
    lock.release()
    RunFolderLock(run_dir).release()
