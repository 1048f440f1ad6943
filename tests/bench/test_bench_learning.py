"""`pixel_fans.bench.learning`'s runs: started, read when finished, trained on for more steps."""

import json
import math
from pathlib import Path

import pytest

from pixel_fans.bench.learning import (
    final_return,
    lead_over,
    learning_run,
    mean_eval_return,
    method_rows,
)


def test_a_run_is_started_read_and_trained_on(tmp_path: Path) -> None:
    run_dir = tmp_path / "cheetah-fans-0"
    command = ["--task", "half_cheetah_wind_aep",
               "--symbolic", "--preset", "debug", "--total-steps", "100", "--eval-every", "50",
               "--run-dir", str(run_dir), "--no-rerun"]
    first, trained = learning_run(run_dir, command, 100)
    assert trained and first == final_return(run_dir)
    assert learning_run(run_dir, command, 100) == (first, False)  # finished: read, not rerun

    longer, trained = learning_run(run_dir, command, 150)  # resumed with --total-steps 150
    assert trained
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    finals = [row["step"] for row in rows if "final/return" in row]
    assert len(finals) == 2 and finals[1] - finals[0] == 50 and rows[-1]["final/return"] == longer
    evals = {row["step"]: row["eval/return"] for row in rows if "eval/return" in row}
    assert max(evals) == finals[1] and min(evals) < finals[0]  # both segments' evaluations
    assert mean_eval_return(run_dir) == pytest.approx(sum(evals.values()) / len(evals))
    with pytest.raises(RuntimeError, match="holds a run of 150 steps, more than the 100"):
        learning_run(run_dir, command, 100)


def test_a_lead_over_sac_comes_with_the_standard_error_of_the_difference() -> None:
    # variances 1 and 4 over 3 seeds each: s.e. = sqrt(1/3 + 4/3)
    lead, error = lead_over([-9.0, -10.0, -11.0], [-10.0, -12.0, -14.0])
    assert lead == pytest.approx(2.0) and error == pytest.approx(math.sqrt(5 / 3))
    lead, error = lead_over([-9.0], [-10.0, -12.0])
    assert lead == pytest.approx(2.0) and math.isnan(error)  # one seed has no spread to judge


def test_the_table_rows_give_means_leads_and_the_normalised_score() -> None:
    rows = method_rows("final return", {"fans": [-9.0, -10.0, -11.0],
                                        "sac": [-10.0, -12.0, -14.0],
                                        "oracle": [-8.0, -8.0, -8.0]})
    assert rows[0].split()[:3] == ["method", "final", "return"]
    fans, sac, oracle = (row.split() for row in rows[1:])
    # mean, std, lead ± s.e. (sqrt(1/3 + 4/3)), (−10 − −12) / (−8 − −12), the seeds
    assert fans == ["fans", "-10.0", "1.0", "+2.0", "±", "1.3", "0.50", "-9.0", "-10.0", "-11.0"]
    assert sac == ["sac", "-12.0", "2.0", "0.00", "-10.0", "-12.0", "-14.0"]
    assert oracle[:7] == ["oracle", "-8.0", "0.0", "+4.0", "±", "1.2", "1.00"]
