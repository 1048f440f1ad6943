"""Run folders a user can trust (`run/folder.py`, the checkpoints' identities), on real debug
runs: nothing is followed out of the folder, nothing of another run or of the user's is used or
overwritten, no code runs that the command did not name, and a full disk loses nothing."""

from __future__ import annotations

import json
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from run_helpers import debug_config, metrics

from pixel_fans.run.checkpoint import CHECKPOINT_DIR, checkpoint_paths
from pixel_fans.run.restore import load
from pixel_fans.train import main, run

RESUME_MORE = ("--total-steps", "200")


def _copy(cheetah_runs: Path, tmp_path: Path, method: str = "fans") -> Path:
    run_dir = tmp_path / f"cheetah-{method}"
    shutil.copytree(cheetah_runs / f"cheetah-{method}", run_dir)
    return run_dir


def _one_line_error(capsys: pytest.CaptureFixture[str], *parts: str, alone: bool = True) -> None:
    """The error is one line, the last, with no traceback; `alone`: nothing before it either
    (refused before anything ran)."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and (len(lines) == 1 or not alone), err
    assert lines[-1].startswith("pixel_fans.train: error: "), lines
    assert all(part in lines[-1] for part in parts), lines[-1]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes()
            for path in sorted(folder.rglob("*")) if path.is_file() and not path.is_symlink()}


@pytest.mark.parametrize("linked", ["metrics.jsonl", CHECKPOINT_DIR])
def test_a_symlink_in_the_folder_is_refused_and_its_target_untouched(
        cheetah_runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        linked: str) -> None:
    run_dir = _copy(cheetah_runs, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (run_dir / linked).rename(elsewhere / linked)
    (run_dir / linked).symlink_to(elsewhere / linked)
    before = _snapshot(elsewhere)
    assert main(["--resume", str(run_dir), *RESUME_MORE]) == 2
    _one_line_error(capsys, f"{run_dir / linked} is a symbolic link")
    assert _snapshot(elsewhere) == before
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / "metrics.jsonl").symlink_to(elsewhere / "metrics.jsonl" if linked ==
                                         "metrics.jsonl" else elsewhere / CHECKPOINT_DIR)
    assert main(["--preset", "debug", "--task", "synthetic_fnmdp", "--run-dir", str(fresh)]) == 2
    _one_line_error(capsys, "is a symbolic link")
    assert _snapshot(elsewhere) == before


def test_a_foreign_checkpoint_is_skipped_with_a_warning_and_never_pruned(
        cheetah_runs: Path, tmp_path: Path) -> None:
    """Another run's checkpoint, renamed to look newest: `load` and `--resume` skip it."""
    run_dir = _copy(cheetah_runs, tmp_path)
    other = checkpoint_paths(cheetah_runs / "cheetah-sac")[0]
    planted = run_dir / CHECKPOINT_DIR / "step_999999999.pt"
    shutil.copy(other, planted)
    own = checkpoint_paths(cheetah_runs / "cheetah-fans")[0].name
    with pytest.warns(UserWarning, match="step_999999999.pt is not this run's .its run id is"):
        loaded = load(run_dir)
    assert loaded.checkpoint.name == own
    index = run_dir / CHECKPOINT_DIR / "index.json"
    kept_index = index.read_text()
    index.unlink()  # without the run id, the task, method and config still tell them apart
    with pytest.warns(UserWarning, match="its method is 'sac', not 'fans'"):
        assert load(run_dir).checkpoint.name == own
    index.write_text(kept_index)
    with pytest.warns(UserWarning, match="is not this run's"):
        assert main(["--resume", str(run_dir), *RESUME_MORE]) == 0
    assert planted.read_bytes() == other.read_bytes()
    assert metrics(run_dir)[-1]["step"] > metrics(cheetah_runs / "cheetah-fans")[-1]["step"]


def test_resume_imports_no_module_its_command_did_not_name(
        cheetah_runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    run_dir = _copy(cheetah_runs, tmp_path)
    marker = tmp_path / "imported"
    modules = tmp_path / "modules"
    modules.mkdir()
    (modules / "planted_module.py").write_text(
        f"from pathlib import Path\nPath({str(marker)!r}).write_text('ran')\n")
    monkeypatch.syspath_prepend(str(modules))
    saved = json.loads((run_dir / "config.json").read_text())
    saved["env"]["env_module"] = "planted_module"
    (run_dir / "config.json").write_text(json.dumps(saved))
    assert main(["--resume", str(run_dir), *RESUME_MORE]) == 2
    _one_line_error(capsys, "its config imports planted_module",
                    "--env-module planted_module to allow")
    assert not marker.exists()
    assert main(["--resume", str(run_dir), *RESUME_MORE, "--env-module", "planted_module"]) == 0
    assert marker.read_text() == "ran"


@pytest.mark.parametrize("users", [{"notes.txt": "mine"}, {"config.json": '{"lr": 0.1}'},
                                   {"graph.json": "{}"}])
def test_a_users_folder_is_refused_and_left_as_it_was(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], users: dict[str, str]) -> None:
    folder = tmp_path / "mine"
    folder.mkdir()
    for name, text in users.items():
        (folder / name).write_text(text)
    assert main(["--preset", "debug", "--task", "synthetic_fnmdp", "--run-dir", str(folder)]) == 2
    _one_line_error(capsys, f"{folder} is not empty ({next(iter(users))})",
                    "holds no pixel_fans run", "pick an empty or new --run-dir")
    assert {path.name: path.read_text() for path in folder.iterdir()} == users


def test_a_start_that_wrote_no_checkpoint_is_started_over(tmp_path: Path) -> None:
    config = debug_config(tmp_path, task="half_cheetah_wind_aep", pixels=False, total_steps=60,
                          eval_every=0)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(config.to_json())
    (run_dir / "metrics.jsonl").write_text('{"step": 1, "init/loss/total": 9.0}\n')
    run(config)
    rows = metrics(run_dir)
    assert {"step": 1, "init/loss/total": 9.0} not in rows  # the earlier start's rows are gone
    assert "final/return" in rows[-1]


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 24 MiB tmpfs: a real file system that fills up."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def _fill(disk: Path) -> Path:
    filler = disk / "filler"
    with open(filler, "wb") as handle:
        try:
            while True:
                handle.write(b"\0" * 65536)
                handle.flush()
        except OSError:
            pass
    return filler


def test_a_full_disk_stops_in_one_line_leaves_no_debris_and_the_run_resumes(
        small_disk: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = debug_config(small_disk, task="half_cheetah_wind_aep", pixels=False)
    run_dir = small_disk / "run"
    run(config, stop_after=60)  # a resumable checkpoint at the first episode end after 60
    kept = [path.name for path in checkpoint_paths(run_dir)]
    filler = _fill(small_disk)
    capsys.readouterr()
    assert main(["--resume", str(run_dir)]) == 2
    _one_line_error(capsys, "No space left on device", f"its last checkpoint {kept[0]} is kept",
                    f"--resume {run_dir}", alone=False)  # after the progress of what it trained
    leftovers = [path for path in run_dir.rglob("*")
                 if path.suffix == ".tmp" or (path.is_file() and path.stat().st_size == 0)]
    assert not leftovers and [path.name for path in checkpoint_paths(run_dir)] == kept
    filler.unlink()
    assert main(["--resume", str(run_dir)]) == 0
    assert "final/return" in metrics(run_dir)[-1]


@pytest.mark.parametrize(("path", "value", "expected"), [
    (("run", "seed"), "x", "run.seed is 'x', expected an integer"),
    (("model", "smoothness"), "wavy", "model.smoothness is 'wavy', expected one of plain"),
    (("run", "sequence_length"), 0, "--sequence-length must be a positive number, got 0"),
])
def test_a_hand_edited_config_json_is_refused_in_one_line(
        cheetah_runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        path: tuple[str, str], value: object, expected: str) -> None:
    run_dir = _copy(cheetah_runs, tmp_path)
    saved = json.loads((run_dir / "config.json").read_text())
    saved[path[0]][path[1]] = value
    (run_dir / "config.json").write_text(json.dumps(saved))
    before = _snapshot(run_dir)
    assert main(["--resume", str(run_dir), *RESUME_MORE]) == 2
    _one_line_error(capsys, expected)
    assert _snapshot(run_dir) == before
