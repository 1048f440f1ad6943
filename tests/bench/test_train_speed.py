"""`pixel_fans.bench.train_speed --quick` on real tiny runs, and the loop's per-part timings."""

import json
from pathlib import Path

import pytest

from pixel_fans.bench.train_speed import PARTS, main
from pixel_fans.run.timing import PREFIX


def test_every_log_row_of_policy_learning_times_the_parts_of_a_step(cheetah_runs: Path) -> None:
    rows = [json.loads(line) for line in
            (cheetah_runs / "cheetah-fans" / "metrics.jsonl").read_text().splitlines()]
    timed = [row for row in rows if PREFIX + "total" in row]
    assert timed and all("loss/total" in row for row in timed)  # with the loss rows
    for row in timed:
        parts = {key[len(PREFIX):]: value for key, value in row.items()
                 if key.startswith(PREFIX)}
        assert {"act", "env", "perceive", "sac", "model_wait", "model_thread"} <= set(parts)
        assert all(value >= 0 for value in parts.values())
        on_main = sum(value for name, value in parts.items()
                      if name not in ("total", "model_thread"))
        assert on_main <= parts["total"] * 1.01  # the model's thread overlaps the rest


def test_quick_bench_prints_each_case_and_the_goals(capsys: pytest.CaptureFixture[str]) -> None:
    main(["--quick"])
    out = capsys.readouterr().out
    table = out[out.index("train_speed on"):].splitlines()
    assert table[1].split()[:4] == ["task", "px", "method", "steps/s"]
    assert table[1].split()[4:] == list(PARTS)
    measured = [line.split() for line in table[2:6]]
    assert [(row[0], row[2]) for row in measured] == [
        ("half_cheetah_wind_aep", "sac"), ("half_cheetah_wind_aep", "fans"),
        ("sawyer_peg", "sac"), ("sawyer_peg", "fans")]
    assert all(float(row[3]) > 0 for row in measured)
    assert "FANS-RL step / SAC step, half_cheetah_wind_aep symbolic: " in out
    assert "goal <= 1.5" in out and "sawyer_peg 16 px: FANS-RL policy" in out
