"""Tiny real training runs for the tests of the scripts that read run directories."""

from pathlib import Path

from pixel_fans.config import TrainConfig, preset_defaults
from pixel_fans.trainer import run


def debug_run(folder: Path, method: str) -> Path:
    """A debug-preset symbolic half_cheetah_wind_aep run of `method` in FOLDER/cheetah-METHOD."""
    values = preset_defaults("debug")
    values.update(task="half_cheetah_wind_aep", pixels=False, method=method, no_rerun=True,
                  run_dir=str(folder / f"cheetah-{method}"))
    run(TrainConfig(**values))
    return folder / f"cheetah-{method}"
