"""Real debug-preset runs that go wrong: truncated and malicious checkpoints, SIGINT / SIGTERM /
SIGKILL sent to a real `python -m pixel_fans.train`, non-finite updates, a simulator that blows up,
and what survives in metrics.jsonl and the Rerun recording.

`robustness_envs` (imported with `--env-module`) holds the two envs that fail on purpose.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import torch
from rerun.chunk import RrdReader

from pixel_fans.run.checkpoint import FORMAT_VERSION, checkpoint_paths, load_checkpoint, load_latest
from pixel_fans.run.config import preset_config
from pixel_fans.train import main
from pixel_fans.viz.__main__ import find_recordings
from pixel_fans.viz.screenshot import headless_viewer
from pixel_fans.viz.summary import RecordingSummary, summarize

SYMBOLIC = "synthetic_fnmdp"  # 50 steps per episode, no simulator start-up cost
INTERRUPT_BUDGET = 90
ENVS = "robustness_envs"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rows(run_dir: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _entities(recording: Path) -> set[str]:
    """Entity paths in a .rrd, read chunk by chunk (works without the footer a crash leaves out)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        return {chunk.entity_path for chunk in RrdReader(recording).stream()}


def _all_finite(value: Any) -> bool:
    if isinstance(value, dict):
        return all(_all_finite(item) for item in value.values())
    if isinstance(value, list | tuple):
        return all(_all_finite(item) for item in value)
    if isinstance(value, torch.Tensor) and value.is_floating_point():
        return bool(torch.isfinite(value).all())
    if isinstance(value, np.ndarray) and np.issubdtype(value.dtype, np.floating):
        return bool(np.isfinite(value).all())
    return not isinstance(value, float) or np.isfinite(value)


# --- 3. checkpoints ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished symbolic run keeping 2 checkpoints: policy step 100 (env step 200) and the end
    (env step 220); the one written after model initialisation (env step 100) is pruned."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    assert main(["--preset", "debug", "--task", SYMBOLIC, "--run-dir", str(run_dir),
                 "--no-rerun", "--keep-checkpoints", "2"]) == 0
    return run_dir


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run_dir, tmp_path / "run"))


def test_last_k_checkpoints_are_kept(finished_run: Path) -> None:
    names = [path.name for path in checkpoint_paths(finished_run)]
    assert names == ["step_000000220.pt", "step_000000200.pt"]
    assert not list((finished_run / "checkpoints").glob("*.tmp"))


def test_truncated_newest_checkpoint_falls_back_with_a_warning(finished_run: Path,
                                                               tmp_path: Path) -> None:
    run_dir = _copy(finished_run, tmp_path)
    newest = checkpoint_paths(run_dir)[0]
    os.truncate(newest, newest.stat().st_size // 2)
    with pytest.warns(UserWarning, match=r"step_000000220\.pt is unreadable .*falling back"):
        assert main(["--preset", "debug", "--resume", str(run_dir)]) == 0
    state, path = load_latest(run_dir)  # the run went on from step 200 and rewrote the end
    assert path == newest and state["policy_steps"] == preset_config("debug").run.total_steps
    assert [p.name for p in checkpoint_paths(run_dir)] == ["step_000000220.pt",
                                                           "step_000000200.pt"]


class _WritesAFile:
    """Unpickling this calls `open(target, "w")`: code that runs when the pickle is loaded."""

    def __init__(self, target: Path) -> None:
        self.target = str(target)

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        return (open, (self.target, "w"))


def test_checkpoint_with_a_pickle_payload_is_refused_and_never_runs(
        finished_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = _copy(finished_run, tmp_path)
    marker, probe = tmp_path / "payload-ran", tmp_path / "payload-ran-in-probe"
    evil = run_dir / "checkpoints" / "step_000000999.pt"
    torch.save({"format_version": FORMAT_VERSION, "step": 999, "evil": _WritesAFile(marker)}, evil)
    probe_file = tmp_path / "probe.pt"
    torch.save({"format_version": FORMAT_VERSION, "evil": _WritesAFile(probe)}, probe_file)
    torch.load(probe_file, weights_only=False)  # a live payload: unsafe loading runs it
    assert probe.exists()
    before = {p.name: _digest(p) for p in run_dir.rglob("*") if p.is_file()}

    assert main(["--preset", "debug", "--resume", str(run_dir)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "step_000000999.pt holds pickled objects" in error[0]
    assert "refusing to load it" in error[0]
    assert not marker.exists()
    assert {p.name: _digest(p) for p in run_dir.rglob("*") if p.is_file()} == before


# --- 4 and 6. signals and a crash, sent to real training processes --------------------------------

@dataclass
class Interrupted:
    run_dir: Path
    returncode: int
    stderr: str


def _start(run_dir: Path) -> tuple[subprocess.Popen[bytes], Path]:
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    log = run_dir.parent / "stderr.txt"
    with open(log, "wb") as stderr:
        process = subprocess.Popen(
            [sys.executable, "-m", "pixel_fans.train", "--preset", "debug", "--task", SYMBOLIC,
             "--run-dir", str(run_dir), "--total-steps", str(INTERRUPT_BUDGET)],
            stdout=subprocess.DEVNULL, stderr=stderr)
    return process, log


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Interrupted]]:
    """Three runs started together (the recording on, as by default). SIGINT and SIGTERM come once
    a run reports policy step 30 of 90, SIGKILL at step 60: what model initialisation logged has
    then long passed Rerun's batching (flushed every 0.2 s) into the file."""
    root = tmp_path_factory.mktemp("interrupted")
    at = {signal.SIGINT: 30, signal.SIGTERM: 30, signal.SIGKILL: 60}
    started = {sig: _start(root / sig.name / "run") for sig in at}
    pending, deadline = dict(started), time.monotonic() + 240
    try:
        while pending and time.monotonic() < deadline:
            for sig, (process, log) in list(pending.items()):
                if f"train {at[sig]}/{INTERRUPT_BUDGET}" in log.read_text(errors="replace"):
                    process.send_signal(sig)
                    del pending[sig]
                elif process.poll() is not None:
                    pytest.fail(f"{sig.name} run ended before its signal: {log.read_text()}")
            time.sleep(0.05)
        assert not pending, "runs never reached the policy phase"
        yield {sig.name: Interrupted(root / sig.name / "run", process.wait(timeout=120),
                                     log.read_text()) for sig, (process, log) in started.items()}
    finally:
        for process, _log in started.values():
            if process.poll() is None:
                process.kill()


@pytest.mark.parametrize(("name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_checkpoints_flushes_the_recording_and_resume_finishes(
        interrupted: dict[str, Interrupted], name: str, code: int) -> None:
    run = interrupted[name]
    assert run.returncode == code, run.stderr
    assert "Traceback" not in run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith(f"pixel_fans.train: {name}: checkpoint written at step ")
    assert f"--resume {run.run_dir}" in last
    state, _ = load_latest(run.run_dir)
    assert state["mid_episode"] and 30 <= state["policy_steps"] < INTERRUPT_BUDGET
    recording = run.run_dir / "recording.rrd"
    RrdReader(recording).store()  # only a flushed, closed recording has the footer this reads
    assert {"/sac/critic_loss", "/loss/rec_dyn"} <= _entities(recording)
    old_metrics, old_recording = (run.run_dir / "metrics.jsonl").read_bytes(), _digest(recording)

    with pytest.warns(UserWarning, match="written mid-episode"):
        assert main(["--preset", "debug", "--resume", str(run.run_dir)]) == 0
    state, _ = load_latest(run.run_dir)
    assert state["policy_steps"] == INTERRUPT_BUDGET
    metrics = (run.run_dir / "metrics.jsonl").read_bytes()
    assert metrics.startswith(old_metrics) and len(metrics) > len(old_metrics)
    assert any("final/return" in row for row in _rows(run.run_dir))
    assert _digest(recording) == old_recording  # the resumed run records into recording.1.rrd
    first, resumed = summarize(recording), summarize(run.run_dir / "recording.1.rrd")
    assert resumed.recording_id == first.recording_id  # so the viewer shows one recording
    first_steps, resumed_steps = _step_range(first), _step_range(resumed)
    assert first_steps[1] <= resumed_steps[0] < resumed_steps[1]

    with headless_viewer(find_recordings(run.run_dir)) as client:  # both parts, as the CLI opens
        recordings = [r for r in client.get_state().recordings
                      if r.store_id.startswith("Recording")]
        assert len(recordings) == 1
        steps = next(t for t in recordings[0].timelines if t.name == "step")
        assert (steps.start, steps.end) == (first_steps[0], resumed_steps[1])


def _step_range(summary: RecordingSummary) -> tuple[int, int]:
    ranges = [entity.ranges["step"] for entity in summary.entities.values()
              if "step" in entity.ranges]
    return min(low for low, _ in ranges), max(high for _, high in ranges)


def test_kill_9_loses_nothing_logged_and_resume_appends(
        interrupted: dict[str, Interrupted]) -> None:
    run = interrupted["SIGKILL"]
    assert run.returncode == -signal.SIGKILL
    rows = _rows(run.run_dir)  # every line is a whole JSON row
    assert any("loss/rec_dyn" in row for row in rows) and any("sac/q" in row for row in rows)
    recording = run.run_dir / "recording.rrd"
    assert {"/graph", "/init/loss/rec_dyn"} <= _entities(recording)  # read without a footer
    old_recording = _digest(recording)
    # A crash in the middle of a write (power loss) can leave half a row: cut the last one.
    metrics = run.run_dir / "metrics.jsonl"
    os.truncate(metrics, metrics.stat().st_size - 9)
    cut = metrics.read_bytes()

    assert main(["--preset", "debug", "--resume", str(run.run_dir)]) == 0
    after = metrics.read_bytes()
    assert after.startswith(cut)
    lines = after.decode().splitlines()
    broken = len(cut.decode().splitlines()) - 1
    with pytest.raises(json.JSONDecodeError):
        json.loads(lines[broken])
    resumed = [json.loads(line) for line in lines[broken + 1:]]
    assert [json.loads(line) for line in lines[:broken]] == rows[:-1]
    assert resumed and any("final/return" in row for row in resumed)
    assert _digest(recording) == old_recording
    RrdReader(run.run_dir / "recording.1.rrd").store()


# --- 5. non-finite updates and simulator instability ---------------------------------------------

def test_non_finite_updates_are_skipped_logged_and_stop_the_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = tmp_path / "run"
    # unclipped inputs, so that SAC's losses overflow too (the default clip holds them finite)
    code = main(["--preset", "debug", "--task", "gym:RobustnessTest/SaturatingSensor-v0",
                 "--env-module", ENVS, "--run-dir", str(run_dir), "--no-rerun",
                 "--total-steps", "400", "--model-every", "1", "--input-clip", "0"])
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 3, error
    assert "updates in a row had non-finite losses or gradients (skipped)" in error
    rows = _rows(run_dir)
    skipped = {key: max(row.get(key) or 0 for row in rows)
               for key in ("model/skipped_updates", "sac/skipped_updates")}
    assert skipped["model/skipped_updates"] >= 1 and skipped["sac/skipped_updates"] >= 1
    assert max(skipped.values()) >= 20
    kept = checkpoint_paths(run_dir)[0]
    assert f"the last good checkpoint {kept} is kept" in error
    state = load_checkpoint(kept)
    assert _all_finite(state["model"]) and _all_finite(state["sac"])
    assert state["policy_steps"] < 400


@pytest.mark.parametrize("pixels", [True, False])
def test_unstable_step_of_a_task_ends_the_episode_with_the_last_finite_observation(
        pixels: bool) -> None:
    from robustness_envs import StiffSpringTask

    env = StiffSpringTask(pixels=pixels, image_size=16, frame_stack=2)
    env.reset(seed=0)
    env.reset()
    obs, info = env.reset()  # the third episode: stiff
    assert info["theta"]["log10_stiffness"] == 60.0
    terminated, steps = False, 0
    while not terminated:
        last, (obs, reward, terminated, truncated, info) = obs, env.step(np.zeros(1, np.float32))
        steps += 1
    assert info["sim_unstable"] and reward == 0.0 and not truncated and steps < 20
    assert obs.shape == ((2, 16, 16, 3) if pixels else (2,)) and np.isfinite(obs).all()
    assert np.array_equal(obs, last)  # the last finite observation stands in
    obs, info = env.reset()
    assert info["theta"]["log10_stiffness"] == 0.0 and "sim_unstable" not in info


@pytest.mark.parametrize("task", ["half_cheetah_wind_aep", "gym:HalfCheetah-v5"])
def test_mujoco_flagging_instability_ends_the_episode(task: str) -> None:
    """A force of 1e30 N makes MuJoCo flag a bad acceleration and reset the state itself (a
    finite state, so only its warning counter tells): the episode ends as an unstable one."""
    from pixel_fans.envs.registry import make_env

    env, spec = make_env(task, seed=0)
    env.reset(seed=0)
    steady = env.step(np.zeros(spec.action_dim, np.float32))
    assert "sim_unstable" not in steady[4] and not steady[2]
    data = env.unwrapped.data
    data.xfrc_applied[data.model.body("torso").id, 0] = 1e30
    after, reward, terminated, truncated, info = env.step(np.zeros(spec.action_dim, np.float32))
    assert info["sim_unstable"] and terminated and reward == 0.0 and not truncated
    assert np.array_equal(after, steady[0])  # the last observation before it, not the reset pose
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number >= 1
    env.close()


def test_simulator_instability_ends_the_episode_and_training_goes_on(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    with pytest.warns(RuntimeWarning, match="simulator became unstable"):
        assert main(["--preset", "debug", "--task", "gym:RobustnessTest/StiffSpring-v0",
                     "--env-module", ENVS, "--run-dir", str(run_dir), "--no-rerun",
                     "--total-steps", "100", "--eval-every", "0"]) == 0
    rows = _rows(run_dir)
    episodes = [row for row in rows if "train/episode_return" in row]
    unstable = [index for index, row in enumerate(episodes) if row.get("train/sim_unstable")]
    assert len(unstable) >= 2 and unstable[0] < len(episodes) - 1
    assert all(episodes[index]["train/episode_length"] < 20 for index in unstable)
    assert not any("model/skipped_updates" in row or "sac/skipped_updates" in row
                   for row in rows)
    values = [value for row in rows for key, value in row.items()
              if key.startswith(("loss/", "sac/"))]
    assert values and all(value is not None for value in values)  # null would mean non-finite
