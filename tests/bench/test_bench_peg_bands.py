"""`bench.peg_bands` on the real Sawyer-Peg: every band, distances from the real scene."""

import pytest

from pixel_fans.bench.peg_bands import SIDEWAYS, band_name, main, measure


@pytest.mark.parametrize("layout", ["surround", "table"])
def test_peg_bands_measures_each_band_from_the_scene(layout: str) -> None:
    rows = measure(episodes=12, seed=0, layout=layout)
    assert set(rows) <= {(s, f) for s in (0, 1) for f in (0, 1)}
    assert sum(row["episodes"] for row in rows.values()) == 12
    for (sideways, _), row in rows.items():
        if layout == "surround":  # every mouth: 3 cm ahead, 8 cm forward and 7.5 cm sideways
            assert 0.10 < row["start_to_goal"] < 0.125
        else:  # the peg head starts at x = -0.09; near holes lie at x ≈ -0.195, far ones -0.345
            assert (0.12 < row["start_to_goal"] < 0.15) if sideways else (
                0.25 < row["start_to_goal"] < 0.29)
        assert 0.0 <= row["success"] <= 1.0 and row["min_to_goal"] <= row["start_to_goal"]
    text = main(["--episodes", "2", "--layout", layout, "--no-hold-peg"])
    assert "start-to-goal m" in text and f"({layout} layout, random gripper)" in text
    assert band_name((1, 0), layout) == f"{SIDEWAYS[layout][1]} sideways, forward low"
