"""`pixel_fans.bench.factor_response` on debug runs: real Half-Cheetah checkpoints, winds held."""

from pathlib import Path

import pytest

from pixel_fans.bench.factor_response import factor_response, main
from pixel_fans.config import TrainConfig, preset_defaults
from pixel_fans.trainer import run


def debug_run(folder: Path, method: str) -> Path:
    values = preset_defaults("debug")
    values.update(task="half_cheetah_wind_aep", pixels=False, method=method, no_rerun=True,
                  run_dir=str(folder / f"cheetah-{method}"))
    run(TrainConfig(**values))
    return folder / f"cheetah-{method}"


def test_held_wind_reaches_every_method(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    runs = tmp_path / "runs"
    for method in ("fans", "oracle"):
        debug_run(runs, method)
    capsys.readouterr()  # the training runs' own output
    response = factor_response(runs / "cheetah-oracle", "wind", [0.0, 40.0], episodes=1,
                               info_key="x_velocity")
    assert response.method == "oracle" and set(response.returns) == {0.0, 40.0}
    assert response.info[40.0] < response.info[0.0]  # the held head wind pushes it back

    assert main([str(runs), "--factor", "wind", "--values", "0", "20", "--episodes", "1",
                 "--info", "x_velocity", "--from-step", "25"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "return / x_velocity, per held value"
    assert [line.split()[0] for line in lines[2:]] == ["cheetah-fans", "cheetah-oracle"]
    assert len(lines[2].split()) == 1 + 2 * 3  # run, then "return / speed" per value

    assert main([str(runs), "--factor", "gravity", "--values", "1"]) == 2
    assert "has no factor 'gravity'; its factors are wind" in capsys.readouterr().err
    assert main([str(tmp_path / "empty"), "--factor", "wind", "--values", "1"]) == 2
    assert "is no run directory and holds none" in capsys.readouterr().err
