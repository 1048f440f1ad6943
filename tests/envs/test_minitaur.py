"""Minitaur tasks on real pybullet: gymnasium contract, mass schedules, dynamics, rendering."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env

from pixel_fans.envs import make_env
from pixel_fans.envs.minitaur import (
    ALIVE_BONUS,
    DRIFT_WEIGHT,
    ENERGY_WEIGHT,
    SHAKE_WEIGHT,
    STATE_NAMES,
    MinitaurTask,
)
from pixel_fans.envs.schedules import (
    minitaur_mass_and_speed,
    minitaur_mass_continuous,
    minitaur_mass_within,
)

VARIANTS = ("mass_cont", "mass_wep", "mass_speed_aep", "speed_aep")


def simulator_mass(env: MinitaurTask) -> float:
    """The torso mass pybullet holds, read straight from the env's own client."""
    return float(p.getDynamicsInfo(env.robot.body, -1, physicsClientId=env.client)[0])


def nominal_mass(env: MinitaurTask) -> float:
    return env.robot.nominal_base_mass


@pytest.fixture
def envs():
    """Builds envs through the registry and closes them all at the end of the test."""
    built: list[MinitaurTask] = []

    def build(variant: str, **kwargs):
        env, spec = make_env(f"minitaur_{variant}", **{"image_size": 16, **kwargs})
        built.append(env)
        return env, spec

    yield build
    for env in built:
        env.close()


@pytest.mark.parametrize("variant", VARIANTS)
def test_check_env_symbolic(envs, variant: str) -> None:
    env, spec = envs(variant)
    check_env(env, skip_render_check=False)
    assert spec.obs_shape == (len(STATE_NAMES),) == (31,)
    assert spec.state_names == STATE_NAMES
    assert spec.theta_s_names == (() if variant == "speed_aep" else ("mass",))
    assert spec.theta_r_names == (("target_speed",) if "speed" in variant else ())
    assert spec.episode_length == 100 and spec.action_dim == 8


def test_check_env_pixels(envs) -> None:
    speed, _ = envs("speed_aep", pixels=True, image_size=32, frame_stack=2)
    check_env(speed)
    env, spec = envs("mass_wep", pixels=True, frame_stack=2)
    check_env(env)
    obs, info = env.reset(seed=1)
    assert obs.shape == spec.obs_shape == (2, 16, 16, 3) and obs.dtype == np.uint8
    assert info["state"].shape == (31,)
    assert spec.change_kind == "within_episode" and spec.change_interval == 20


def test_continuous_mass_follows_schedule_every_step_and_across_resets(envs) -> None:
    env, _ = envs("mass_cont")
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    assert simulator_mass(env) == pytest.approx(nominal_mass(env) * minitaur_mass_continuous(0))
    seen = []
    for episode, episode_steps in enumerate((6, 4)):
        for _ in range(episode_steps):
            t = env.global_step  # the step about to be simulated, under the info's mass
            assert info["theta"]["mass"] == pytest.approx(minitaur_mass_continuous(t))
            assert simulator_mass(env) == pytest.approx(
                nominal_mass(env) * minitaur_mass_continuous(t))
            seen.append(simulator_mass(env))
            *_, info = env.step(rng.uniform(-1, 1, 8))
        _, info = env.reset()  # next episode: the global step goes on
        assert info["episode"] == episode + 1 and info["global_step"] == len(seen)
        t = env.global_step
        assert simulator_mass(env) == pytest.approx(nominal_mass(env) * minitaur_mass_continuous(t))
    assert len(set(seen)) == len(seen)  # a new mass at every step


def test_within_episode_mass_changes_every_20_steps(envs) -> None:
    env, _ = envs("mass_wep")
    env.reset(seed=3)
    masses = []
    for _ in range(45):
        t = env.global_step  # the mass this step runs under is already in place
        assert simulator_mass(env) == pytest.approx(nominal_mass(env) * minitaur_mass_within(t))
        masses.append(simulator_mass(env))
        env.step(np.zeros(8))
    change_points = [k for k in range(1, 45) if masses[k] != masses[k - 1]]
    assert change_points == [20, 40]
    env.reset()  # episode 1 starts at global step 45, inside the third block
    assert simulator_mass(env) == pytest.approx(nominal_mass(env) * minitaur_mass_within(45))


def test_across_episode_mass_and_target_speed(envs) -> None:
    env, _ = envs("mass_speed_aep")
    rng = np.random.default_rng(1)
    _, info = env.reset(seed=5)
    for episode in range(4):
        mass, speed = minitaur_mass_and_speed(episode)
        assert info["episode"] == episode
        assert info["theta"] == pytest.approx({"mass": mass, "target_speed": speed})
        assert info["target_speed"] == pytest.approx(speed)
        for _ in range(3):
            obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 8))
            assert simulator_mass(env) == pytest.approx(nominal_mass(env) * mass)
            v_x, v_y, v_z = obs[-3:]
            assert info["forward_velocity"] == pytest.approx(v_x, abs=1e-5)
            expected = (ALIVE_BONUS - abs(v_x - speed) - ENERGY_WEIGHT * info["energy"]
                        - DRIFT_WEIGHT * abs(v_y) - SHAKE_WEIGHT * abs(v_z))
            assert reward == pytest.approx(expected, abs=1e-5)
        _, info = env.reset()
    assert minitaur_mass_and_speed(1) != minitaur_mass_and_speed(2)


def rollout(env: MinitaurTask, actions: np.ndarray) -> np.ndarray:
    """Base positions `(T, 3)` after each of `actions` `(T, 8)`, from the current state."""
    positions = []
    for action in actions:
        env.step(action)
        positions.append(env.robot.base_pose()[0])
    return np.array(positions)


def test_heavier_torso_changes_the_dynamics(envs) -> None:
    env, _ = envs("mass_speed_aep")
    actions = np.random.default_rng(2).uniform(-1, 1, (25, 8))
    light_episode = 9  # m = 1 + 0.5 sin(4.5) ≈ 0.51
    heavy_episode = 3  # m = 1 + 0.5 sin(1.5) ≈ 1.50
    runs = {}
    for episode in (light_episode, heavy_episode):
        env.reset(seed=0)
        for _ in range(episode):
            env.reset()
        assert env.episode == episode
        runs[episode] = rollout(env, actions)
    env.reset(seed=0)
    for _ in range(heavy_episode):
        env.reset()
    again = rollout(env, actions)
    np.testing.assert_array_equal(again, runs[heavy_episode])  # same mass: same trajectory
    gap = np.abs(runs[light_episode] - runs[heavy_episode]).max()
    assert gap > 0.01, f"base trajectories differ by only {gap:.4f} m"
    standing = {}
    for episode in (light_episode, heavy_episode):
        env.reset(seed=0)
        for _ in range(episode):
            env.reset()
        standing[episode] = rollout(env, np.zeros((15, 8)))[-5:, 2].mean()
    assert standing[heavy_episode] < standing[light_episode] - 0.002  # the torso sags lower


def test_two_live_envs_are_isolated_and_render_their_own_scenes(envs) -> None:
    actions = np.random.default_rng(3).uniform(-1, 1, (12, 8))
    alone, _ = envs("mass_cont", pixels=True, frame_stack=1)
    alone.reset(seed=0)
    alone_frames = [alone.step(a)[0][-1] for a in actions]
    alone.close()

    first, _ = envs("mass_cont", pixels=True, frame_stack=1)
    second, _ = envs("mass_cont", pixels=True, frame_stack=1)
    assert first.client != second.client
    first.reset(seed=0)
    second.reset(seed=0)
    for action in actions:
        obs_a, _, _, _, info_a = first.step(action)
        obs_b, _, _, _, info_b = second.step(-action)
    frame_a, frame_b = obs_a[-1], obs_b[-1]
    np.testing.assert_array_equal(frame_a, alone_frames[-1])  # the other env did not interfere
    for frame in (frame_a, frame_b):
        assert frame.shape == (16, 16, 3) and frame.dtype == np.uint8
        assert frame.std() > 5.0, "blank frame"
    assert np.abs(frame_a.astype(int) - frame_b.astype(int)).mean() > 1.0
    assert not np.allclose(info_a["state"], info_b["state"])
    second.close()
    np.testing.assert_array_equal(first.render(), frame_a)  # closing one leaves the other drawing


def test_fall_terminates_and_time_limit_truncates(envs) -> None:
    env, _ = envs("mass_cont")
    env.reset(seed=0)
    position, _ = env.robot.base_pose()
    on_its_side = p.getQuaternionFromEuler([math.pi / 2, 0, 0])
    p.resetBasePositionAndOrientation(env.robot.body, position.tolist(), on_its_side,
                                      physicsClientId=env.client)
    _, _, terminated, truncated, info = env.step(np.zeros(8))
    assert terminated and not truncated and info["fallen"]

    env.reset()
    for step in range(1, 101):
        _, _, terminated, truncated, info = env.step(np.zeros(8))
        assert not terminated, f"standing still fell at step {step}"
        assert truncated == (step == 100)


def test_a_step_upright_pays_more_than_the_zero_after_a_fall(envs) -> None:
    """A fall ends the episode, so a step upright must pay more than nothing: with the bonus off
    every step pays at most 0 and falling at once is the best return there is."""
    def standing_rewards(**options) -> np.ndarray:
        env, _ = envs("mass_cont", **options)
        env.reset(seed=0)
        return np.array([env.step(np.zeros(8))[1] for _ in range(100)])

    assert ALIVE_BONUS == 1.0
    assert (standing_rewards() > 0).all()
    assert (standing_rewards(alive_bonus=0.0) <= 0).all()


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="variant"):
        MinitaurTask(variant="mass_sideways")
    with pytest.raises(ValueError, match="camera"):
        MinitaurTask(camera="overhead")
