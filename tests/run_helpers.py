"""Tiny real training runs for the tests: debug-preset configs, runs and their metrics."""

import json
from pathlib import Path

from pixel_fans.run.config import TrainConfig, preset_defaults
from pixel_fans.train import run


def debug_run(folder: Path, method: str) -> Path:
    """A debug-preset symbolic half_cheetah_wind_aep run of `method` in FOLDER/cheetah-METHOD."""
    run(debug_config(folder, f"cheetah-{method}", task="half_cheetah_wind_aep", pixels=False,
                     method=method))
    return folder / f"cheetah-{method}"


def debug_config(tmp_path: Path, name: str = "run", **overrides: object) -> TrainConfig:
    """The debug preset with its run dir at TMP_PATH/NAME, no recording, and `overrides`."""
    values = preset_defaults("debug")
    values.update({"run_dir": str(tmp_path / name), "no_rerun": True, **overrides})
    return TrainConfig(**values)


def metrics(run_dir: Path) -> list[dict]:
    """metrics.jsonl's rows without the timings (`perf/`), which differ between runs."""
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in row.items() if not k.startswith("perf/")} for row in rows]
