"""Tiny real training runs for the tests: debug-preset configs, runs and their metrics."""

import json
from pathlib import Path

import torch

from pixel_fans.run.checkpoint import checkpoint_paths
from pixel_fans.run.config import (
    FLAT_NAMES,
    SWITCHES,
    TrainConfig,
    get_path,
    preset_config,
    with_values,
)
from pixel_fans.train import run


def debug_run(folder: Path, method: str) -> Path:
    """A debug-preset symbolic half_cheetah_wind_aep run of `method` in FOLDER/cheetah-METHOD."""
    run(debug_config(folder, f"cheetah-{method}", task="half_cheetah_wind_aep", pixels=False,
                     method=method))
    return folder / f"cheetah-{method}"


def debug_config(tmp_path: Path, name: str = "run", **overrides: object) -> TrainConfig:
    """The debug preset with its run dir at TMP_PATH/NAME, no recording, and `overrides`."""
    return with_values(preset_config("debug"),
                       {"run_dir": str(tmp_path / name), "no_rerun": True, **overrides})


def write_flat_config(run_dir: Path, *drop: str) -> None:
    """Rewrite RUN_DIR/config.json flat, as runs wrote it before the sections, without the
    names in `drop` (as runs saved before those fields existed)."""
    config = TrainConfig.from_json((run_dir / "config.json").read_text())
    flat: dict[str, object] = {"preset": config.preset, "method": config.method}
    flat.update({name: get_path(config, path) for name, path in FLAT_NAMES.items()})
    flat.update({name: get_path(config, path) == value
                 for name, (path, value) in SWITCHES.items()})
    for name in drop:
        del flat[name]
    (run_dir / "config.json").write_text(json.dumps(flat, indent=2))
    for path in checkpoint_paths(run_dir):  # which then carried no identity, and the flat config
        stored = torch.load(path, weights_only=True)
        del stored["identity"]
        stored["config"] = json.dumps(flat)
        torch.save(stored, path)
    (run_dir / "checkpoints" / "index.json").unlink()


def metrics(run_dir: Path) -> list[dict]:
    """metrics.jsonl's rows without the timings (`perf/`), which differ between runs."""
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in row.items() if not k.startswith("perf/")} for row in rows]
