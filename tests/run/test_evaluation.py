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
