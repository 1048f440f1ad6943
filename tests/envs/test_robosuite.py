"""robosuite Lift (Sawyer) with the cube-mass change, on the real robosuite / MuJoCo simulator."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pixel_fans.envs import make_env
from pixel_fans.envs.robosuite_tasks import lift_mass_scale

TASK = "robosuite_lift_mass"
GRAVITY = 9.81


@pytest.fixture(scope="module")
def symbolic():
    env, spec = make_env(TASK, seed=0)
    yield env, spec
    env.close()


@pytest.fixture(scope="module")
def pixel_pair():
    first, _ = make_env(TASK, pixels=True, image_size=32, frame_stack=2, seed=0)
    second, _ = make_env(TASK, pixels=True, image_size=32, frame_stack=2, seed=1)
    yield first, second
    second.close()
    first.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_env_checker_passes_symbolic_and_pixels(symbolic, pixel_pair) -> None:
    env, spec = symbolic
    check_env(env, skip_render_check=False)
    assert spec.obs_shape == (60,) and spec.state_dim == len(spec.state_names) == 60
    assert spec.action_dim == 7 and spec.episode_length == 100
    assert spec.theta_s_names == ("cube_mass_scale",) and spec.change_kind == "across_episode"
    check_env(pixel_pair[0], skip_render_check=False)
    assert pixel_pair[0].observation_space.shape == (2, 32, 32, 3)


def test_cube_mass_in_the_model_follows_the_schedule(symbolic) -> None:
    env, _ = symbolic
    lift = env.unwrapped
    _, info = env.reset(seed=0)
    m0 = lift.nominal_cube_mass
    assert 0.05 < m0 < 0.1  # 1000 kg/m³ × a 4.0–4.4 cm cube
    for episode in range(6):
        if episode:
            _, info = env.reset()
        expected = m0 * (1 + 0.5 * np.sin(0.5 * episode))
        assert info["theta"]["cube_mass_scale"] == pytest.approx(lift_mass_scale(episode))
        assert lift.mj_model.body_mass[lift.cube_body_id] == pytest.approx(expected)
        assert lift.mj_model.body_subtreemass[lift.cube_body_id] == pytest.approx(expected)
        assert info["cube_mass"] == pytest.approx(expected)
        *_, info = env.step(np.zeros(7))
        assert info["cube_mass"] == pytest.approx(expected)
    assert env.reset(seed=0)[1]["cube_mass"] == pytest.approx(m0)


def test_a_heavier_cube_rises_less_under_the_same_upward_push(symbolic) -> None:
    """A constant force F on the cube lifts it by ½ (F/m − g) t²: the model's mass acts."""
    env, _ = symbolic
    lift = env.unwrapped
    force = 1.6 * lift.nominal_cube_mass * GRAVITY
    env.reset(seed=0)
    rises = {}
    for episode in range(4):  # mass scales 1.0, 1.24, 1.42, 1.50
        if episode:
            env.reset()
        start = lift.mj_data.xpos[lift.cube_body_id, 2].copy()
        lift.mj_data.xfrc_applied[lift.cube_body_id, 2] = force
        for _ in range(3):
            env.step(np.zeros(7))
        lift.mj_data.xfrc_applied[lift.cube_body_id] = 0.0
        rises[episode] = lift.mj_data.xpos[lift.cube_body_id, 2] - start
        expected = 0.5 * (force / lift.cube_mass - GRAVITY) * (3 / 20) ** 2
        assert rises[episode] == pytest.approx(expected, rel=0.2)
    assert rises[0] > rises[1] > rises[2] > rises[3] > 0
    assert rises[0] > 5 * rises[3]


def test_same_seed_same_initial_states_and_trajectory(symbolic) -> None:
    env, _ = symbolic
    other, _ = make_env(TASK, seed=0)
    actions = np.random.default_rng(3).uniform(-1, 1, (5, 7))
    try:
        runs = []
        for e in (env, other, env):
            states = [e.reset(seed=7)[0], e.reset()[0]]
            for action in actions:
                states.append(e.step(action)[0])
            runs.append(np.stack(states))
        np.testing.assert_array_equal(runs[0], runs[1])
        np.testing.assert_array_equal(runs[0], runs[2])
        cube = slice(env.unwrapped.state_names.index("cube_pos_0"), None)
        moved = env.reset(seed=8)[0]
        assert not np.allclose(moved[cube], runs[0][0][cube])  # another seed places it elsewhere
    finally:
        other.close()


def test_frames_are_uint8_upright_scenes_of_their_own_env(pixel_pair) -> None:
    first, second = pixel_pair
    obs_a, info_a = first.reset(seed=0)
    obs_b, info_b = second.reset(seed=1)
    assert obs_a.dtype == np.uint8 and obs_a.shape == (2, 32, 32, 3)
    frame_a = obs_a[-1]
    assert frame_a.std() > 10 and len(np.unique(frame_a.reshape(-1, 3), axis=0)) > 20
    # the two envs hold different scenes (the cube sits elsewhere) and render each its own
    assert not np.allclose(info_a["state"][-10:-7], info_b["state"][-10:-7])
    assert np.abs(frame_a.astype(int) - obs_b[-1].astype(int)).sum() > 0
    np.testing.assert_array_equal(first.render(), frame_a)
    # upright: the bright table top lies in the lower half, the darker background above it
    gray = frame_a.mean(axis=2)
    assert gray[24:].mean() > gray[:8].mean()
    # stepping moves the arm, and the stack keeps the newest frame last
    obs, *_ = first.step(np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0]))
    np.testing.assert_array_equal(obs[0], frame_a)
    assert not np.array_equal(obs[1], frame_a)
    # closing one env frees only its own renderer and simulation
    second.render()
    second.close()
    second.close()
    np.testing.assert_array_equal(first.render(), obs[1])
