"""`pixel_fans.bench.factor_response` on debug runs: real Half-Cheetah checkpoints, winds held."""

from pathlib import Path

import pytest

from pixel_fans.bench.factor_response import factor_response, main


def test_held_wind_reaches_every_method(cheetah_runs: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    runs = cheetah_runs
    capsys.readouterr()  # the training runs' own output
    response = factor_response(runs / "cheetah-oracle", "wind", [0.0, 40.0], episodes=1,
                               info_key="x_velocity")
    assert response.method == "oracle" and set(response.returns) == {0.0, 40.0}
    assert response.info[40.0] < response.info[0.0]  # the held head wind pushes it back

    assert main([str(runs), "--factor", "wind", "--values", "0", "20", "--episodes", "1",
                 "--info", "x_velocity", "--from-step", "25"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "return / x_velocity, per held value"
    assert [line.split()[0] for line in lines[2:]] == ["cheetah-fans", "cheetah-oracle",
                                                      "cheetah-sac"]
    assert len(lines[2].split()) == 1 + 2 * 3  # run, then "return / speed" per value

    told = [factor_response(runs / "cheetah-oracle", "wind", [40.0], episodes=1, told=value)
            for value in (None, 40.0, 0.0)]
    assert told[1].returns == told[0].returns  # told the wind it meets: as if not told
    assert told[2].returns != told[0].returns  # told another: the θ input changed the actions
    assert main([str(runs / "cheetah-oracle"), "--factor", "wind", "--values", "0", "20",
                 "--episodes", "1", "--told", "0", "20"]) == 0
    heads = [line for line in capsys.readouterr().out.splitlines() if line.startswith("return")]
    assert heads == [f"return, per held value, the Oracle's θ input set to {value}"
                     for value in (0, 20)]
    assert main([str(runs), "--factor", "wind", "--values", "0", "--told", "0"]) == 2
    assert "is a fans run; --told sets the Oracle's θ input" in capsys.readouterr().err

    assert main([str(runs), "--factor", "gravity", "--values", "1"]) == 2
    assert "has no factor 'gravity'; its factors are wind" in capsys.readouterr().err
    assert main([str(tmp_path / "empty"), "--factor", "wind", "--values", "1"]) == 2
    assert "is no run directory and holds none" in capsys.readouterr().err
