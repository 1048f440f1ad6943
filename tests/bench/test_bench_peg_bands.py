"""`bench.peg_bands` on the real Sawyer-Peg: every band, distances from the real scene."""

from pixel_fans.bench.peg_bands import BANDS, main, measure


def test_peg_bands_measures_each_band_from_the_scene() -> None:
    rows = measure(episodes=12, seed=0)
    assert set(rows) <= set(BANDS) and sum(row["episodes"] for row in rows.values()) == 12
    for (sideways, _), row in rows.items():
        # the peg head starts at x = -0.09; the near holes lie at x ≈ -0.195, the far ones -0.345
        assert (0.12 < row["start_to_goal"] < 0.15) if sideways else (
            0.25 < row["start_to_goal"] < 0.29)
        assert 0.0 <= row["success"] <= 1.0 and row["min_to_goal"] <= row["start_to_goal"]
    assert "start-to-goal m" in main(["--episodes", "2"])
