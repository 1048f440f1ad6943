"""`pixel_fans.bench.theta` on the debug preset: a real Half-Cheetah initialisation, tiny model."""

from pathlib import Path

from pixel_fans.bench.theta import report
from pixel_fans.config import TrainConfig, preset_defaults


def test_theta_report_covers_every_factor_at_every_step(tmp_path: Path) -> None:
    values = preset_defaults("debug")
    values.update(task="half_cheetah_wind_aep", pixels=False, method="fans", init_episodes=4,
                  no_rerun=True, run_dir=str(tmp_path))
    table = report(TrainConfig(**values), (0, 5))
    assert set(table) == {"wind"}
    assert set(table["wind"]) == {"all", "episodes", "step 0", "step 5"}  # 4 winds: all defined
    assert all(0.0 <= value <= 1.0 for value in table["wind"].values())
