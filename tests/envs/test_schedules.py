"""Each schedule equals the appendix's formula at chosen (i, t)."""

import math

import numpy as np
import pytest

from pixel_fans.envs import schedules as sch
from pixel_fans.envs.cheetah import cheetah_schedules


@pytest.mark.parametrize("t", [0, 1, 157, 1000, 12345])
def test_continuous_and_within_formulas(t: int) -> None:
    assert sch.wind_continuous(t) == pytest.approx(10 + 10 * math.sin(0.005 * t))
    assert sch.wind_within(t) == pytest.approx(10 + 10 * math.sin(0.4 * math.floor(t / 10)))
    assert sch.minitaur_mass_continuous(t) == pytest.approx(1.0 + 0.75 * math.sin(0.005 * t))
    assert sch.minitaur_mass_within(t) == pytest.approx(1.0 + 0.75 * math.sin(0.3 * (t // 20)))


@pytest.mark.parametrize("i", [0, 1, 7, 10, 11, 1500, 2999])
def test_across_episode_formulas(i: int) -> None:
    assert sch.wind_across_sine(i) == pytest.approx(10 + 10 * math.sin(0.5 * i))
    expected_damping = 10 + 3 * 1.01 ** (-math.ceil(i / 10)) * math.sin(0.5 * i)
    assert sch.wind_across_damping(i) == pytest.approx(expected_damping)
    assert sch.wind_across_linear(i) == pytest.approx(5 + 0.02 * abs(i - 1500))
    assert sch.cheetah_target_speed(i) == pytest.approx(1.5 + 1.5 * math.sin(0.2 * i))
    wind, speed = sch.cheetah_wind_and_speed(i, 0.3)
    assert (wind, speed) == pytest.approx(
        (10 + 10 * math.sin(0.3 * i), 1.5 + 1.5 * math.sin(0.3 * i))
    )
    assert sch.reach_goal_offset(i) == pytest.approx(
        (0.1 * abs(math.cos(0.2 * i)), 0.1 * math.sin(0.5 * i), 0.2)
    )
    mass, speed = sch.minitaur_mass_and_speed(i)
    assert (mass, speed) == pytest.approx(
        (1 + 0.5 * math.sin(0.5 * i), 0.3 + 0.2 * math.sin(0.5 * i))
    )


def test_change_points_by_kind() -> None:
    (within,), _, _ = cheetah_schedules("wind_wep")
    assert [s for s in range(35) if within.changes_at(s, episode_start=False)] == [0, 10, 20, 30]
    assert within.changes_at(7, episode_start=True)
    (continuous,), _, _ = cheetah_schedules("wind_cont")
    assert all(continuous.changes_at(s, episode_start=False) for s in range(5))
    (across,), _, _ = cheetah_schedules("wind_aep")
    assert not any(across.changes_at(s, episode_start=False) for s in range(60))
    assert across.changes_at(3, episode_start=True)


def test_schedule_checks_its_names_and_kind() -> None:
    with pytest.raises(ValueError, match="unknown change kind"):
        sch.FactorSchedule(("x",), "sometimes", lambda i, t, rng: {"x": 0.0}, "x")
    bad = sch.FactorSchedule(("x",), sch.ACROSS_EPISODE, lambda i, t, rng: {"y": 0.0}, "x")
    with pytest.raises(ValueError, match="expected"):
        bad(0, 0, np.random.default_rng(0))


def test_rng_state_round_trip() -> None:
    rng = np.random.default_rng(3)
    rng.random(5)
    clone = sch.restore_rng(sch.rng_state(rng))
    assert np.array_equal(rng.random(4), clone.random(4))
