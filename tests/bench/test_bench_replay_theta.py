"""`pixel_fans.bench.replay_theta` on debug Half-Cheetah runs: the θ stored in a real replay."""

from pathlib import Path

import numpy as np
import pytest

from pixel_fans.bench.replay_theta import main, replay_correlations
from pixel_fans.run.checkpoint import load_latest
from pixel_fans.run.restore import RunDirError


def test_replay_theta_scores_fans_runs_and_refuses_the_rest(
        cheetah_runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = cheetah_runs
    capsys.readouterr()  # the training runs' own output

    scores = replay_correlations(runs / "cheetah-fans", bins=3)
    dims = [f"theta_{group}{i}" for group in "sr" for i in range(4)]  # the debug θ sizes
    assert set(scores) == {(dim, "wind") for dim in dims}
    assert all(len(rs) == 3 for rs in scores.values())
    # One slice: the r of the checkpoint's own arrays (unwrapped: the debug replay is not full).
    replay = load_latest(runs / "cheetah-fans")[0]["replay"]["arrays"]
    for name, key in (("theta_s0", "theta_s"), ("theta_r0", "theta_r")):
        expected = np.corrcoef(replay[key][:, 0].double(), replay["theta_true"][:, 0].double())
        assert replay_correlations(runs / "cheetah-fans", bins=1)[(name, "wind")] == (
            pytest.approx([expected[0, 1]]))

    assert main([str(runs), "--bins", "3"]) == 0  # the folder's SAC run is skipped
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("Pearson r of the replay's inferred θ")
    assert [line.split()[:4] for line in lines[1:]] == [
        ["cheetah-fans", dim, "~", "wind"] for dim in dims]

    with pytest.raises(RunDirError, match="sac run: only FANS-RL infers θ"):
        replay_correlations(runs / "cheetah-sac", bins=3)
    assert main([str(runs / "cheetah-sac")]) == 2
    assert "no FANS-RL run" in capsys.readouterr().err
    assert main([str(runs / "cheetah-fans"), "--bins", "1000"]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("pixel_fans.bench.replay_theta: error:") and "lower --bins" in error
    assert "\n" not in error
