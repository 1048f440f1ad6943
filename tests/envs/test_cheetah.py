"""Half-Cheetah tasks on the real MuJoCo simulator, and the base env's contract through them."""

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pixel_fans.envs import make_env
from pixel_fans.envs import schedules as sch

CHEETAH_TASKS = [
    "half_cheetah_wind_cont",
    "half_cheetah_wind_aep",
    "half_cheetah_wind_aep_damping",
    "half_cheetah_wind_aep_linear",
    "half_cheetah_wind_wep",
    "half_cheetah_joint_aep",
    "half_cheetah_speed_aep",
    "half_cheetah_wind_speed_aep",
]


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("task", CHEETAH_TASKS)
@pytest.mark.parametrize("pixels", [False, True])
def test_env_checker_passes(task: str, pixels: bool) -> None:
    env, spec = make_env(task, pixels=pixels, image_size=32, frame_stack=2, seed=0)
    check_env(env, skip_render_check=False)
    assert spec.obs_shape == ((2, 32, 32, 3) if pixels else (17,))
    env.close()


def _factor_times(env, episodes: int, steps: int) -> list[tuple[int, dict]]:
    """`(t, info)` pairs, t the global step whose factor the info should report: the step about
    to run (what the next action meets), except after an episode's last step, where nothing
    follows and it stays the one that just ran (t - 1)."""
    pairs = []
    for _ in range(episodes):
        _, info = env.reset()
        pairs.append((info["global_step"], info))
        for _ in range(steps):
            *_, truncated, info = env.step(np.zeros(6))
            pairs.append((info["global_step"] - int(truncated), info))
    return pairs


def test_across_episode_theta_follows_schedule_and_seed_restarts_it() -> None:
    env, _ = make_env("half_cheetah_wind_aep")
    env.reset(seed=5)
    winds = [env.reset()[1]["theta"]["wind"] for _ in range(6)]
    assert winds == pytest.approx([sch.wind_across_sine(i) for i in range(1, 7)])
    assert env.reset(seed=5)[1]["theta"]["wind"] == pytest.approx(sch.wind_across_sine(0))
    *_, info = env.step(np.zeros(6))
    assert info["theta"]["wind"] == pytest.approx(sch.wind_across_sine(0))


def test_within_and_continuous_use_the_global_step() -> None:
    env, _ = make_env("half_cheetah_wind_wep", seed=0)
    pairs = _factor_times(env, episodes=2, steps=50)
    assert {round(info["theta"]["wind"], 6) for _, info in pairs} == {
        round(sch.wind_within(t), 6) for t in range(0, 100, 10)
    }
    for t, info in pairs:
        assert info["theta"]["wind"] == pytest.approx(sch.wind_within(t))
    env, _ = make_env("half_cheetah_wind_cont", seed=0)
    pairs = _factor_times(env, episodes=2, steps=50)
    assert pairs[-1][1]["global_step"] == 100
    for t, info in pairs:
        assert info["theta"]["wind"] == pytest.approx(sch.wind_continuous(t))


def test_wind_and_speed_degree_is_settable() -> None:
    env, _ = make_env("half_cheetah_wind_speed_aep", degree=0.3, seed=0)
    env.reset()
    theta = env.reset()[1]["theta"]
    assert theta == pytest.approx(
        {"wind": 10 + 10 * np.sin(0.3), "target_speed": 1.5 + 1.5 * np.sin(0.3)}
    )


def test_target_speed_enters_the_reward() -> None:
    env, _ = make_env("half_cheetah_speed_aep", seed=0)
    env.reset()
    _, reward, _, _, info = env.step(np.zeros(6))
    assert reward == pytest.approx(-abs(info["x_velocity"] - info["theta"]["target_speed"]))


def test_info_reports_the_torso_pitch_of_the_state() -> None:
    env, _ = make_env("half_cheetah_wind_aep", seed=0)
    env.reset()
    for _ in range(5):
        obs, _, _, _, info = env.step(np.ones(6))
    assert info["torso_pitch"] == pytest.approx(float(obs[1])) and info["torso_pitch"] != 0.0


def test_wind_moves_the_cheetah() -> None:
    def displacement(task: str) -> tuple[float, np.ndarray]:
        env, _ = make_env(task, seed=1)
        first, _ = env.reset()
        for _ in range(40):
            env.step(np.zeros(6))
        return float(env.unwrapped.data.qpos[0]), first

    windy, windy_start = displacement("half_cheetah_wind_aep_linear")  # f_w(0) = 35 N
    calm, calm_start = displacement("half_cheetah_speed_aep")  # no wind
    assert np.array_equal(windy_start, calm_start)  # one seed, one initial state
    assert windy < calm - 0.3  # pushed back by the head wind


def test_wind_scale_multiplies_the_force_not_theta() -> None:
    def run(wind_scale: float) -> tuple[float, float, float]:
        env, _ = make_env("half_cheetah_wind_aep_linear", seed=1, wind_scale=wind_scale)
        _, info = env.reset()
        force = float(env.unwrapped.data.xfrc_applied[env.unwrapped.model.body("torso").id, 0])
        for _ in range(40):
            env.step(np.zeros(6))
        return info["theta"]["wind"], force, float(env.unwrapped.data.qpos[0])

    (theta, force, x), (theta2, force2, x2) = run(1.0), run(2.0)
    assert theta == theta2 == pytest.approx(35.0)  # f_w(0), the schedule's value either way
    assert (force, force2) == (pytest.approx(-35.0), pytest.approx(-70.0))
    assert x2 < x - 0.3  # pushed back further
    with pytest.raises(ValueError, match="wind_scale must be >= 0"):
        make_env("half_cheetah_wind_aep", wind_scale=-1)


def test_held_factor_overrides_the_schedule_through_change_points() -> None:
    env, _ = make_env("half_cheetah_wind_wep", seed=0)  # changes every 10 steps
    env.unwrapped.hold_factors({"wind": 7.0})
    torso = env.unwrapped.model.body("torso").id
    for t, info in _factor_times(env, episodes=2, steps=25):
        assert info["theta"]["wind"] == 7.0, t
        assert env.unwrapped.data.xfrc_applied[torso, 0] == -7.0
    env.unwrapped.hold_factors({})  # released: the schedule again from the next reset
    _, info = env.reset()
    assert info["theta"]["wind"] == pytest.approx(sch.wind_within(info["global_step"]))
    with pytest.raises(ValueError, match=r"no change factor gravity.*are wind"):
        env.unwrapped.hold_factors({"gravity": 1.0})


def test_disabled_joint_gets_zero_actuation() -> None:
    env, _ = make_env("half_cheetah_joint_aep", seed=2)
    seen = set()
    for _ in range(12):
        _, info = env.reset()
        joint = int(info["theta"]["disabled_joint"])
        seen.add(joint)
        *_, info = env.step(np.ones(6))
        ctrl = env.unwrapped.data.ctrl
        assert ctrl[joint] == 0.0 and np.all(np.delete(ctrl, joint) == 1.0)
    assert len(seen) > 1  # drawn per episode


def test_state_dict_round_trip_continues_the_process() -> None:
    env, _ = make_env("half_cheetah_joint_aep", seed=4)
    env.reset()
    env.step(np.zeros(6))
    state = env.unwrapped.state_dict()
    expected = [env.reset()[1]["theta"] for _ in range(5)]
    restored, _ = make_env("half_cheetah_joint_aep", seed=99)
    restored.unwrapped.load_state_dict(state)
    assert [restored.reset()[1]["theta"] for _ in range(5)] == expected


def test_frames_uint8_stacked_newest_last_not_blank() -> None:
    env, _ = make_env("half_cheetah_wind_aep", pixels=True, image_size=24, frame_stack=3, seed=0)
    obs, _ = env.reset()
    assert obs.shape == (3, 24, 24, 3) and obs.dtype == np.uint8
    assert np.array_equal(obs[0], obs[2])  # the first frame fills the stack
    previous = obs
    rng = np.random.default_rng(0)
    for _ in range(4):
        obs, *_ = env.step(rng.uniform(-1, 1, 6))
        assert np.array_equal(obs[:-1], previous[1:])  # shifted by one
        assert np.array_equal(obs[-1], env.render())  # newest last
        previous = obs
    assert obs[-1].std() > 5 and not np.array_equal(obs[-1], obs[0])
    env.close()


def test_two_live_envs_render_their_own_scenes() -> None:
    first, _ = make_env("half_cheetah_wind_aep", pixels=True, image_size=32, seed=0)
    second, _ = make_env("half_cheetah_wind_aep", pixels=True, image_size=32, seed=1)
    first.reset(), second.reset()
    for _ in range(15):
        first.step(np.ones(6))
        second.step(-np.ones(6))
    a, b = first.render(), second.render()
    assert not np.array_equal(a, b)
    # Re-rendering one does not disturb the other, and closing one leaves the other drawing.
    assert np.array_equal(first.render(), a)
    third, _ = make_env("half_cheetah_wind_aep", pixels=True, image_size=32, seed=2)
    third.reset()
    third.close()
    assert np.array_equal(second.render(), b) and b.std() > 5
    first.close(), second.close()


@pytest.mark.parametrize("task", ["half_cheetah_wind_wep", "half_cheetah_wind_cont"])
def test_the_info_theta_is_the_wind_the_next_action_meets(task: str) -> None:
    """An Oracle reads θ from the info of o_t: at a change point too, that must be the wind the
    step taken at o_t runs under (the force MuJoCo applies during it), never the previous one."""
    env, _ = make_env(task, seed=0)
    base = env.unwrapped
    _, info = env.reset()
    for _ in range(25):  # across the within-episode change points at global steps 10 and 20
        t = info["global_step"]
        applied = -base.data.xfrc_applied[base._torso, 0] / base.wind_scale
        assert info["theta"]["wind"] == pytest.approx(applied)
        expected = sch.wind_within(t) if task.endswith("wep") else sch.wind_continuous(t)
        assert applied == pytest.approx(expected)
        *_, info = env.step(np.zeros(6))


ACROSS_EPISODE_FORMULAS = {  # C.1, written out here, not imported from the schedules
    "half_cheetah_wind_aep": ("wind", lambda i: 10 + 10 * math.sin(0.5 * i)),
    "half_cheetah_wind_aep_damping": (
        "wind", lambda i: 10 + 3 * 1.01 ** (-math.ceil(i / 10)) * math.sin(0.5 * i)),
    "half_cheetah_wind_aep_linear": ("wind", lambda i: 5 + 0.02 * abs(i - 1500)),
    "half_cheetah_speed_aep": ("target_speed", lambda i: 1.5 + 1.5 * math.sin(0.2 * i)),
}


@pytest.mark.parametrize("task", sorted(ACROSS_EPISODE_FORMULAS))
def test_across_episode_schedules_through_the_env(task: str) -> None:
    name, formula = ACROSS_EPISODE_FORMULAS[task]
    env, _ = make_env(task, seed=0)
    seen = [env.reset()[1]["theta"][name] for _ in range(12)]
    env.close()
    assert seen == pytest.approx([formula(i) for i in range(12)])


def test_schedule_values_at_chosen_episodes() -> None:
    env, _ = make_env("half_cheetah_wind_speed_aep", seed=0, degree=0.3)
    theta = [env.reset()[1]["theta"] for _ in range(4)]
    env.close()
    # f_w = 10 + 10 sin(0.3 i), v_g = 1.5 + 1.5 sin(0.3 i) at i = 3: sin(0.9) = 0.783327
    assert theta[3] == pytest.approx({"wind": 17.83327, "target_speed": 2.674990}, abs=1e-5)
    env, _ = make_env("half_cheetah_wind_aep_damping", seed=0)
    winds = [env.reset()[1]["theta"]["wind"] for _ in range(12)]
    env.close()
    # i = 11: 10 + 3 · 1.01^-2 · sin(5.5) = 10 − 3 · 0.980296 · 0.705540
    assert winds[11] == pytest.approx(7.925085, abs=1e-5)
