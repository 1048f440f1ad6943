"""Progress and stopping in every phase: the display of a phase, and real training processes
signalled while they collect random episodes, fit the initial model and evaluate."""

from __future__ import annotations

import io
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pixel_fans.run.checkpoint import checkpoint_paths, load_latest
from pixel_fans.run.interrupts import stop_at_once
from pixel_fans.run.progress import PhaseProgress, format_duration

SYMBOLIC = "half_cheetah_wind_aep"
SIGNAL_DEADLINE_S = 20.0
"""Issue 23: a signal at any moment of initialisation ends the run within 20 s."""


class Terminal(io.StringIO):
    """A text stream that says it is a terminal, as stderr does in a shell."""

    def isatty(self) -> bool:
        return True


def test_a_phase_prints_a_line_per_tenth_where_stderr_is_no_terminal() -> None:
    stream = io.StringIO()
    progress = PhaseProgress("model initialisation", 20, "updates", stream)
    for _ in range(20):
        progress.advance()
    progress.close()
    lines = stream.getvalue().splitlines()
    assert lines[0] == "model initialisation 0/20 updates | 0%"
    assert len(lines) == 11, lines  # the start and every tenth
    assert lines[5].startswith("model initialisation 10/20 updates | 50% | ")
    assert " updates/s | ETA " in lines[5]
    assert lines[-1].startswith("model initialisation 20/20 updates | 100% | ")
    assert " | took 0:0" in lines[-1]


def test_a_long_tenth_still_prints_a_line_every_interval() -> None:
    stream = io.StringIO()
    progress = PhaseProgress("model initialisation", 1000, "updates", stream, quiet_s=0.0)
    progress.advance()
    progress.advance()
    assert [line.split(" | ")[0] for line in stream.getvalue().splitlines()] == [
        "model initialisation 0/1000 updates", "model initialisation 1/1000 updates",
        "model initialisation 2/1000 updates"]


def test_a_phase_rewrites_one_line_on_a_terminal() -> None:
    stream = Terminal()
    progress = PhaseProgress("random episodes", 3, "episodes", stream, refresh_s=0.0)
    for _ in range(3):
        progress.advance()
    progress.close()
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")
    assert text.count("\r") == 5  # drawn at the start, after each episode, at the close
    assert "random episodes 3/3 episodes | 100%" in text.rsplit("\r", 1)[1]


def test_a_phase_without_a_stream_is_silent() -> None:
    progress = PhaseProgress("evaluation", 2, "episodes", None)
    progress.advance()
    progress.close()
    assert progress.done == 1


@pytest.mark.parametrize(("seconds", "shown"), [(9.4, "0:09"), (247, "4:07"), (3909, "1:05:09"),
                                                (-1, "0:00")])
def test_durations_read_as_clock_times(seconds: float, shown: str) -> None:
    assert format_duration(seconds) == shown


SET_UP_SIGNAL_AFTER_S = 1.0
"""Well after the interpreter started `main` (tens of ms), well before torch's import ends."""


def _train(run_dir: Path, *flags: str) -> tuple[subprocess.Popen[bytes], Path]:
    log = run_dir.parent / f"{run_dir.name}.stderr"
    with open(log, "wb") as stderr:
        process = subprocess.Popen(
            [sys.executable, "-m", "pixel_fans.train", "--preset", "debug", "--task", SYMBOLIC,
             "--run-dir", str(run_dir), "--no-rerun", *flags],
            stdout=subprocess.DEVNULL, stderr=stderr, stdin=subprocess.DEVNULL)
    return process, log


def _signal_when(process: subprocess.Popen[bytes], log: Path, text: str,
                 sig: signal.Signals) -> float:
    """Send `sig` once `text` shows on the run's stderr; the seconds until it exited."""
    deadline = time.monotonic() + 180
    while text not in log.read_text(errors="replace"):
        assert process.poll() is None, log.read_text()
        assert time.monotonic() < deadline, f"never saw {text!r}: {log.read_text()}"
        time.sleep(0.05)
    sent = time.monotonic()
    process.send_signal(sig)
    process.wait(timeout=120)
    return time.monotonic() - sent


@pytest.mark.parametrize(("phase", "flags", "sig", "code"), [
    ("random episodes", ("--init-episodes", "100000"), signal.SIGINT, 130),
    ("model initialisation", ("--init-updates", "100000"), signal.SIGTERM, 143),
])
def test_a_signal_during_initialisation_ends_the_run_within_seconds(
        tmp_path: Path, phase: str, flags: tuple[str, ...], sig: signal.Signals,
        code: int) -> None:
    run_dir = tmp_path / "run"
    process, log = _train(run_dir, *flags)
    seconds = _signal_when(process, log, f"{phase} 0/", sig)
    stderr = log.read_text()
    assert process.returncode == code, stderr
    assert seconds < SIGNAL_DEADLINE_S, seconds
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"pixel_fans.train: {sig.name} while "), last
    assert "nothing to resume; run the same command again" in last
    assert not checkpoint_paths(run_dir)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_set_up_says_so_in_one_line(tmp_path: Path, sig: signal.Signals,
                                                    code: int) -> None:
    """Sent while torch and the simulators are still being imported (seconds of set-up)."""
    run_dir = tmp_path / "run"
    process, log = _train(run_dir)
    time.sleep(SET_UP_SIGNAL_AFTER_S)
    process.send_signal(sig)
    assert process.wait(timeout=120) == code, log.read_text()
    stderr = log.read_text()
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert stderr.startswith(f"pixel_fans.train: {sig.name} "), stderr
    assert "run the same command again" in stderr  # set-up or initialisation: nothing to resume


SET_UP_PROBE = """
import os, signal, sys, time
from pixel_fans.run.interrupts import stop_at_once


class Dropped:
    def __del__(self):  # what is raised here is printed and dropped, as C++ that called Python
        os.kill(os.getpid(), signal.SIGTERM)  # drops it or aborts (torch's import did)
        time.sleep(5)


with stop_at_once("probe"):
    print("written before the signal")  # stdout is a pipe: still in its buffer
    if sys.argv[1] == "caught":
        try:  # library code that catches it (numpy's lazy attribute import did)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except BaseException:
            pass
    else:
        Dropped()
print("went on after the signal")
"""


@pytest.mark.parametrize("where", ["caught", "dropped"])
def test_a_set_up_signal_ends_the_process_where_no_exception_would_reach_the_command(
        where: str) -> None:
    done = subprocess.run([sys.executable, "-c", SET_UP_PROBE, where], capture_output=True,
                          stdin=subprocess.DEVNULL, timeout=120)
    assert done.returncode == 143, done.stderr
    assert done.stdout.decode() == "written before the signal\n"
    assert done.stderr.decode() == ("probe: SIGTERM during set-up, before training started: "
                                    "nothing to resume; run the same command again\n")


def test_set_up_handlers_are_restored_after_the_block() -> None:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    with stop_at_once("probe"):
        assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_a_second_signal_stops_at_once_with_its_own_message(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    process, log = _train(run_dir, "--init-updates", "100000")
    deadline = time.monotonic() + 180
    while "model initialisation 0/" not in log.read_text(errors="replace"):
        assert process.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=120) == 143, log.read_text()
    stderr = log.read_text()
    last = stderr.strip().splitlines()[-1]
    assert "Traceback" not in stderr and last.startswith("pixel_fans.train: SIGTERM "), stderr
    assert "a second time: stopped at once" in last or "nothing to resume" in last, last


def test_a_signal_during_an_evaluation_keeps_it_due_for_the_resumed_run(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    process, log = _train(run_dir, "--eval-every", "60", "--eval-episodes", "1000",
                          "--total-steps", "120")
    _signal_when(process, log, "evaluation 0/1000", signal.SIGINT)
    stderr = log.read_text()
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert "checkpoint written at step" in stderr.strip().splitlines()[-1]
    state, _ = load_latest(run_dir)
    assert state["next_eval"] == 60 and state["last_eval_step"] == -1
    assert not state["mid_episode"]
