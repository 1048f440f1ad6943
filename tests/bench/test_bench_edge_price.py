"""`pixel_fans.bench.edge_price`: the fit that prices a θ^s edge, and a real debug run read."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from pixel_fans.bench.edge_price import StatePrice, break_even, edge_price, explained_share, main
from pixel_fans.model.config import FNVAEConfig
from pixel_fans.run.restore import RunDirError, load_config


def test_the_fit_explains_a_factor_and_its_square_and_nothing_else() -> None:
    rng = np.random.default_rng(0)
    factor = rng.uniform(0, 40, (5000, 1))
    noise = rng.standard_normal(5000)
    residual = np.stack([0.01 * factor[:, 0] + 0.1, 1e-3 * factor[:, 0] ** 2, noise,
                         0.02 * factor[:, 0] + 0.5 * noise, np.full(5000, 3.0)], axis=1)
    share = explained_share(residual, factor)
    assert share[0] == pytest.approx(1.0) and share[1] == pytest.approx(1.0)
    assert 0.0 <= share[2] < 0.003  # three features over 5,000 steps of noise
    explained = 0.02 ** 2 * 40 ** 2 / 12  # var(0.02 f), f uniform on [0, 40]
    expected = explained / (explained + 0.5 ** 2)
    assert share[3] == pytest.approx(expected, abs=0.02)
    assert share[4] == 0.0  # no spread to explain


def test_the_best_gain_is_the_likelihood_an_exact_input_buys() -> None:
    assert StatePrice("s", 0.1, 1.0, 0.5).best_gain == pytest.approx(0.5 * math.log(2))
    assert StatePrice("s", 0.1, 1.0, 0.0).best_gain == 0.0
    assert math.isfinite(StatePrice("s", 0.1, 1.0, 1.0).best_gain)


def test_the_break_even_counts_the_terms_that_read_the_dynamics_masks() -> None:
    default = FNVAEConfig()
    assert break_even(default) == pytest.approx(0.5 * 0.1 / (0.8 * 2))  # rec_dyn and mates
    alone = dataclasses.replace(default, segment_mates=0)
    assert break_even(alone) == pytest.approx(0.5 * 0.1 / 0.8)


def test_a_fans_run_is_priced_state_by_state_and_others_are_refused(
        cheetah_runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()  # the training runs' own output
    result = edge_price(cheetah_runs / "cheetah-fans")
    assert result.checkpoint.startswith("step_")
    assert result.break_even == break_even(load_config(cheetah_runs / "cheetah-fans").model) > 0
    assert [s.name for s in result.states][:2] == ["q_rootz", "q_rooty"]
    assert len(result.states) == 17
    for state in result.states:
        assert 0.0 <= state.edge_probability <= 1.0 and state.residual_rms > 0
        assert 0.0 <= state.r_squared <= 1.0 and math.isfinite(state.best_gain)
    assert edge_price(cheetah_runs / "cheetah-fans") == result  # the whole replay: no draw

    assert main([str(cheetah_runs), "--top", "3"]) == 0  # the folder's other runs are skipped
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("cheetah-fans (step_") and "breaks even at" in lines[0]
    assert lines[1].split()[:2] == ["state", "edge"] and len(lines) == 5
    gains = [float(line.split()[4]) for line in lines[2:]]
    assert gains == sorted(gains, reverse=True)
    assert gains[0] == pytest.approx(max(s.best_gain for s in result.states), abs=1e-4)

    with pytest.raises(RunDirError, match="sac run without a FANS-RL model"):
        edge_price(cheetah_runs / "cheetah-sac")
    assert main([str(cheetah_runs / "cheetah-oracle")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("pixel_fans.bench.edge_price: error:") and "\n" not in error
    with pytest.raises(SystemExit):
        main([str(cheetah_runs), "--top", "-1"])
    assert "--top must be >= 0" in capsys.readouterr().err
