"""Checkpoints: atomic writes, pruning, fallback past a truncated file, refusal of pickles."""

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from pixel_fans.run.checkpoint import (
    FORMAT_VERSION,
    NoCheckpoint,
    RunIdentity,
    UnsafeCheckpoint,
    checkpoint_paths,
    load_latest,
    save_checkpoint,
)

OURS = RunIdentity("a" * 32, "synthetic_fnmdp", "fans", "0" * 16)


def _payload(step: int) -> dict:
    return {"weights": torch.full((3,), float(step)), "frames": np.arange(6, dtype=np.uint8),
            "rng": {"state": 2**63 + step, "name": "PCG64"}, "counter": np.int64(step),
            "history": [1.5, (2, "x")]}


def test_round_trip_keeps_types_and_prunes(tmp_path: Path) -> None:
    for step in (10, 20, 30, 40):
        save_checkpoint(tmp_path, step, _payload(step), keep=2, identity=OURS)
    assert [p.name for p in checkpoint_paths(tmp_path)] == ["step_000000040.pt",
                                                            "step_000000030.pt"]
    loaded, path = load_latest(tmp_path)
    assert path.name == "step_000000040.pt" and loaded["step"] == 40
    assert torch.equal(loaded["weights"], torch.full((3,), 40.0))
    assert loaded["frames"].dtype == np.uint8 and loaded["frames"].tolist() == list(range(6))
    assert loaded["rng"] == {"state": 2**63 + 40, "name": "PCG64"} and loaded["counter"] == 40
    assert loaded["history"] == [1.5, (2, "x")]
    assert not list((tmp_path / "checkpoints").glob("*.tmp"))


def test_pruning_deletes_only_the_runs_own_checkpoints(tmp_path: Path) -> None:
    foreign = RunIdentity("b" * 32, "synthetic_fnmdp", "fans", "0" * 16)
    save_checkpoint(tmp_path, 5, _payload(5), keep=1, identity=foreign)
    (tmp_path / "checkpoints" / "index.json").unlink()  # as if copied in from elsewhere
    planted = (tmp_path / "checkpoints" / "step_000000005.pt").rename(
        tmp_path / "checkpoints" / "step_000000999.pt")  # renamed to look newest
    for step in (10, 20, 30):
        save_checkpoint(tmp_path, step, _payload(step), keep=1, identity=OURS)
    assert planted.exists()  # not this run's: never pruned
    assert [p.name for p in checkpoint_paths(tmp_path)] == [planted.name, "step_000000030.pt"]

    def foreign_check(state: dict) -> str | None:
        return None if state["identity"]["run_id"] == OURS.run_id else "another run"

    with pytest.warns(UserWarning, match="step_000000999.pt is not this run's"):
        loaded, _ = load_latest(tmp_path, foreign_check)
    assert loaded["step"] == 30 and loaded["identity"]["run_id"] == OURS.run_id


def test_a_failed_write_leaves_no_temporary_file(tmp_path: Path) -> None:
    save_checkpoint(tmp_path, 1, _payload(1), keep=3, identity=OURS)
    with pytest.raises(AttributeError, match="Can't pickle"):  # fails mid-write
        save_checkpoint(tmp_path, 2, {"bad": lambda: None}, keep=3, identity=OURS)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [
        "index.json", "step_000000001.pt"]


def test_truncated_newest_falls_back_with_a_warning(tmp_path: Path) -> None:
    save_checkpoint(tmp_path, 1, _payload(1), keep=3, identity=OURS)
    newest = save_checkpoint(tmp_path, 2, _payload(2), keep=3, identity=OURS)
    size = newest.stat().st_size
    with open(newest, "r+b") as handle:
        handle.truncate(size // 2)
    with pytest.warns(UserWarning, match="step_000000002.pt is unreadable"):
        loaded, path = load_latest(tmp_path)
    assert loaded["step"] == 1 and path.name == "step_000000001.pt"


class _WritesAFile:
    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):
        return (open, (self.target, "w"))


def test_pickle_payload_is_refused_and_never_runs(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    torch.save({"format_version": FORMAT_VERSION, "step": 5, "evil": _WritesAFile(str(marker))},
               folder / "step_000000005.pt")
    if marker.exists():  # torch.save itself must not have run it
        os.remove(marker)
    with pytest.raises(UnsafeCheckpoint, match="refusing"):
        load_latest(tmp_path)
    assert not marker.exists()


def test_empty_run_dir_says_so(tmp_path: Path) -> None:
    with pytest.raises(NoCheckpoint, match="no readable checkpoint"):
        load_latest(tmp_path)
