"""`pixel_fans.bench.theta` on the debug preset: a real Half-Cheetah initialisation, tiny model."""

import re
from pathlib import Path

import pytest

from pixel_fans.bench.theta import report
from pixel_fans.run.config import preset_config, with_values


def test_theta_report_covers_every_factor_at_every_step(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    values = dict(task="half_cheetah_wind_aep", pixels=False, method="fans", init_episodes=4,
                  task_options="wind_scale=2", no_rerun=True, run_dir=str(tmp_path))
    table = report(with_values(preset_config("debug"), values), (0, 5))
    assert set(table) == {"wind"}
    assert set(table["wind"]) == {"all", "episodes", "step 0", "step 5"}  # 4 winds: all defined
    assert all(0.0 <= value <= 1.0 for value in table["wind"].values())
    # each θ dimension's own signed r, so that θ^s and θ^r can be told apart
    line = next(row for row in capsys.readouterr().out.splitlines() if "by dimension" in row)
    signed = dict(re.findall(r"(theta_[sr]\d) ([+-](?:\d\.\d\d|nan))", line))
    assert set(signed) == {f"theta_{group}{i}" for group in "sr" for i in range(4)}  # debug
    defined = [abs(float(r)) for r in signed.values() if not r.endswith("nan")]
    assert max(defined) == pytest.approx(table["wind"]["all"], abs=0.006)  # its largest |r|
