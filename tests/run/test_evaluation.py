"""`eval/theta_corr/<factor>`: whether the inferred θ carries a true change factor."""

import numpy as np
import pytest

from pixel_fans.envs.registry import make_env
from pixel_fans.run.evaluation import theta_correlations


def test_theta_correlation_takes_the_best_inferred_dimension_whatever_its_sign() -> None:
    env, spec = make_env("half_cheetah_wind_speed_aep", seed=0)  # θ^s wind, θ^r target_speed
    env.close()
    rng = np.random.default_rng(0)
    wind, speed = rng.uniform(0, 20, 400), np.full(400, 1.5)
    noise = rng.standard_normal(400)
    inferred = np.column_stack([noise, 1.0 - 0.3 * wind, np.zeros(400)])  # 2nd dim: wind, flipped
    result = theta_correlations(spec, inferred, np.column_stack([wind, speed]))
    assert set(result) == {"eval/theta_corr/wind"}  # the speed did not vary: left out
    assert np.isclose(result["eval/theta_corr/wind"], 1.0)

    unrelated = theta_correlations(spec, np.column_stack([noise, np.zeros(400)]),
                                   np.column_stack([wind, speed]))
    assert unrelated["eval/theta_corr/wind"] < 0.2
    assert theta_correlations(spec, np.zeros((400, 2)), np.column_stack([wind, speed])) == {}


def test_a_constant_float32_factor_counts_as_constant() -> None:
    env, spec = make_env("half_cheetah_wind_aep", seed=0)
    env.close()
    wind = np.full((100, 1), 17.071, np.float32)  # its float32 std is 1.9e-6, not 0
    inferred = np.random.default_rng(0).standard_normal((100, 2)).astype(np.float32)
    assert theta_correlations(spec, inferred, wind) == {}


def test_goal_distances_keep_each_episodes_final_and_smallest_value() -> None:
    from pixel_fans.run.progress import GoalDistances, mean_metrics

    distances = GoalDistances()
    for value in (0.3, 0.1, 0.2):
        distances.update({"peg_to_goal": value, "success": False, "x_velocity": 5.0})
    first = distances.metrics("eval")
    assert first == {"eval/peg_to_goal_final": 0.2, "eval/peg_to_goal_min": 0.1}
    distances.reset()
    distances.update({"peg_to_goal": 0.4})
    assert mean_metrics([first, distances.metrics("eval")]) == pytest.approx(
        {"eval/peg_to_goal_final": 0.3, "eval/peg_to_goal_min": 0.25})


def test_a_run_keeps_its_last_evaluations_theta_mapped_onto_the_factor(tmp_path) -> None:
    import csv
    import json

    from run_helpers import debug_config

    from pixel_fans.train import run

    run(debug_config(tmp_path, task="half_cheetah_wind_aep", pixels=False, eval_episodes=3))
    rows = list(csv.DictReader((tmp_path / "run" / "theta_trace.csv").open()))
    assert list(rows[0]) == ["episode", "global_step", "true/wind", "fit/wind"]
    assert [row["episode"] for row in rows] == [str(e) for e in range(3) for _ in range(50)]
    steps = [int(row["global_step"]) for row in rows]
    assert steps == list(range(steps[0], steps[0] + 150))  # the process the agent was at
    truth = np.array([float(row["true/wind"]) for row in rows])
    fit = np.array([float(row["fit/wind"]) for row in rows])
    final = json.loads((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()[-1])
    # an affine least-squares fit keeps the mean and has the dimension's |r| with the truth
    assert fit.mean() == pytest.approx(truth.mean(), abs=1e-3)
    assert np.corrcoef(fit, truth)[0, 1] == pytest.approx(final["final/theta_corr/wind"],
                                                          abs=1e-3)
