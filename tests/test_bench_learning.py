"""`pixel_fans.bench.learning`'s runs: started, read when finished, trained on for more steps."""

import json
import math
import sys
from pathlib import Path

import pytest

from pixel_fans.bench.learning import final_return, lead_over, train_run


def test_a_run_is_started_read_and_trained_on(tmp_path: Path) -> None:
    run_dir = tmp_path / "cheetah-fans-0"
    command = [sys.executable, "-m", "pixel_fans.train", "--task", "half_cheetah_wind_aep",
               "--symbolic", "--preset", "debug", "--total-steps", "100", "--eval-every", "50",
               "--run-dir", str(run_dir), "--no-rerun"]
    first, trained = train_run(run_dir, command, 100)
    assert trained and first == final_return(run_dir)
    assert train_run(run_dir, command, 100) == (first, False)  # finished: read, not rerun

    longer, trained = train_run(run_dir, command, 150)  # resumed with --total-steps 150
    assert trained
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    finals = [row["step"] for row in rows if "final/return" in row]
    assert len(finals) == 2 and finals[1] - finals[0] == 50 and rows[-1]["final/return"] == longer
    with pytest.raises(RuntimeError, match="holds a run of 150 steps, more than the 100"):
        train_run(run_dir, command, 100)


def test_a_lead_over_sac_comes_with_the_standard_error_of_the_difference() -> None:
    # variances 1 and 4 over 3 seeds each: s.e. = sqrt(1/3 + 4/3)
    lead, error = lead_over([-9.0, -10.0, -11.0], [-10.0, -12.0, -14.0])
    assert lead == pytest.approx(2.0) and error == pytest.approx(math.sqrt(5 / 3))
    lead, error = lead_over([-9.0], [-10.0, -12.0])
    assert lead == pytest.approx(2.0) and math.isnan(error)  # one seed has no spread to judge
