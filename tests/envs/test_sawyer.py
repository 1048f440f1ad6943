"""Sawyer-Peg and Sawyer-Reaching on Meta-World's real simulator, rendered off-screen at ≤ 32 px."""

import copy
import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pixel_fans.envs import make_env
from pixel_fans.envs import sawyer as sw

# C.2's bands, written out: forward 0.44-0.45 or 0.60-0.61, sideways -0.08 to -0.07 or 0.07-0.08.
# Surround layout (the default; envs/sawyer.py): the goal is the hole's mouth, at x -0.12 (3 cm in
# front of the peg head's start at -0.09), y the forward band, z the head's start height 0.205
# plus the sideways band. Table layout: Meta-World's box at y the forward band and x -0.30 plus
# the sideways band, the goal its hole site 0.03 in front of the box and 0.13 above it.
FORWARD_BANDS = ((0.44, 0.45), (0.60, 0.61))
SURROUND_Z_BANDS = ((0.125, 0.135), (0.275, 0.285))
TABLE_BOX_X_BANDS = ((-0.38, -0.37), (-0.23, -0.22))
HOLE_ABOVE_BOX = (0.03, 0.0, 0.13)
MOUTH_ABOVE_BOX = (0.10, 0.0, 0.13)


def _band(goal: np.ndarray, layout: str = "surround") -> tuple[int, int] | None:
    """(sideways band, forward band) indices of a peg goal, or None when it lies in no band."""
    goal = np.asarray(goal)
    forward = [i for i, (lo, hi) in enumerate(FORWARD_BANDS) if lo < goal[1] < hi]
    if layout == "surround":
        sideways = [i for i, (lo, hi) in enumerate(SURROUND_Z_BANDS) if lo < goal[2] < hi]
        placed = abs(goal[0] + 0.12) < 1e-12
    else:
        box = goal - HOLE_ABOVE_BOX
        sideways = [i for i, (lo, hi) in enumerate(TABLE_BOX_X_BANDS) if lo < box[0] < hi]
        placed = abs(box[2]) < 1e-12
    if len(sideways) != 1 or len(forward) != 1 or not placed:
        return None
    return sideways[0], forward[0]


def _peg_head(env) -> np.ndarray:
    return env.unwrapped._mw._get_site_pos("pegHead").copy()


@pytest.fixture(params=sw.PEG_LAYOUTS)
def peg(request):
    env, _ = make_env("sawyer_peg", seed=0, layout=request.param)
    yield env
    env.close()


@pytest.fixture
def table_peg():
    """The table layout with the appendix's indicator reward and Meta-World's own gripper
    action: the task as it was before the surround layout."""
    env, _ = make_env("sawyer_peg", seed=0, layout="table", reward="indicator", hold_peg=False)
    yield env
    env.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("task", ["sawyer_peg", "sawyer_reach"])
@pytest.mark.parametrize("pixels", [False, True])
def test_env_checker_passes(task: str, pixels: bool) -> None:
    env, spec = make_env(task, pixels=pixels, image_size=32, frame_stack=2, seed=0)
    check_env(env, skip_render_check=False)
    assert spec.obs_shape == ((2, 32, 32, 3) if pixels else (18,))
    names = {"sawyer_peg": ("goal_y", "goal_z"), "sawyer_reach": sw.GOAL_NAMES}[task]
    assert spec.theta_r_names == names and spec.theta_s_names == ()
    assert spec.episode_length == {"sawyer_peg": 40, "sawyer_reach": 150}[task]
    env.close()


def test_peg_goals_lie_in_the_four_bands_and_repeat_per_seed(peg) -> None:
    layout = peg.unwrapped.layout
    global_rng = np.random.get_state()
    goals = [peg.reset(seed=11)[1]["goal"]] + [peg.reset()[1]["goal"] for _ in range(49)]
    assert all(_band(goal, layout) is not None for goal in goals), goals
    assert {_band(goal, layout) for goal in goals} == {(0, 0), (0, 1), (1, 0), (1, 1)}
    assert len({tuple(goal) for goal in goals}) == 50
    # Meta-World's global-RNG goal draw is never used.
    after = np.random.get_state()
    assert np.array_equal(global_rng[1], after[1]) and global_rng[2:] == after[2:]
    again = [peg.reset(seed=11)[1]["goal"]] + [peg.reset()[1]["goal"] for _ in range(49)]
    assert np.array_equal(np.array(again), np.array(goals))
    other = peg.reset(seed=12)[1]["goal"]
    assert not np.array_equal(other, goals[0])
    _, info = peg.reset()
    named = sw.GOAL_NAMES[1:] if layout == "surround" else sw.GOAL_NAMES  # x fixed: not a factor
    assert info["theta"] == dict(zip(named, info["goal"][-len(named):], strict=True))
    # The scene holds the drawn goal: the box where its hole (mouth) is the goal, the site on it.
    mw = peg.unwrapped._mw
    np.testing.assert_allclose(mw.model.body("box").pos, info["box"])
    np.testing.assert_allclose(mw.model.site("goal").pos, info["goal"])
    above = MOUTH_ABOVE_BOX if layout == "surround" else HOLE_ABOVE_BOX
    np.testing.assert_allclose(info["box"] + above, info["goal"])


def test_env_goals_follow_the_sampler_on_the_factor_rng(peg) -> None:
    layout = peg.unwrapped.layout
    peg.reset(seed=5)
    for _ in range(3):
        expected = sw.sample_peg_goal(copy.deepcopy(peg.unwrapped._factor_rng), layout)
        np.testing.assert_array_equal(peg.reset()[1]["goal"], expected)
    draws = [sw.sample_peg_goal(np.random.default_rng(3), layout) for _ in range(2)]
    assert np.array_equal(draws[0], draws[1]) and _band(draws[0], layout) is not None


def test_peg_starts_grasped_lifted_and_goal_independent(peg) -> None:
    obs, info = peg.reset(seed=4)
    assert info["global_step"] == 0 and info["episode"] == 0
    starts, goals = [obs], [info["goal"]]
    for _ in range(3):
        obs, info = peg.reset()
        starts.append(obs)
        goals.append(info["goal"])
    names = peg.unwrapped.state_names
    state = dict(zip(names, starts[0], strict=True))
    assert state["gripper"] < 0.35  # closed on the 3 cm peg
    assert state["peg_z"] > 0.1  # lifted off the table (it lies at 0.015 before the pre-roll)
    # between the four goals (surround), or at the hole's height (table)
    height = {"surround": 0.205, "table": 0.13}[peg.unwrapped.layout]
    assert _peg_head(peg)[2] == pytest.approx(height, abs=0.01)
    assert len({tuple(goal) for goal in goals}) == 4
    np.testing.assert_allclose(np.array(starts), np.repeat(starts[:1], 4, axis=0), atol=1e-4)
    # The pre-roll counts in neither the episode length nor the global step.
    for step in range(40):
        *_, truncated, info = peg.step(np.zeros(peg.action_space.shape))
        assert truncated == (step == 39)
    assert info["global_step"] == 40
    assert peg.reset()[1]["global_step"] == 40


def test_scripted_controller_scores_in_every_band(peg) -> None:
    peg.reset(seed=0)
    first_reward: dict[tuple[int, int], int] = {}
    for _ in range(40):
        _, info = peg.reset()
        band = _band(info["goal"], peg.unwrapped.layout)
        if band in first_reward:
            continue
        for step in range(40):
            _, reward, terminated, truncated, info = peg.step(peg.unwrapped.scripted_action())
            distance = np.linalg.norm(_peg_head(peg) - info["goal"])
            # the shaped reward (the default): the appendix's indicator minus the distance
            assert reward == pytest.approx(float(distance <= 0.05) - distance)
            assert info["success"] == (distance <= 0.05)
            assert info["peg_to_goal"] == pytest.approx(distance) and not terminated
            if info["success"] and band not in first_reward:
                first_reward[band] = step + 1
        assert truncated and band in first_reward, f"no reward in band {band}: {info}"
        if len(first_reward) == 4:
            break
    assert len(first_reward) == 4 and max(first_reward.values()) <= 35, first_reward


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_metaworld_expert_inserts_from_the_grasped_start_in_the_near_band(table_peg) -> None:
    # Imported here: importing metaworld first would load MuJoCo before pixel_fans.envs picks
    # the GL backend.
    from metaworld.policies import SawyerPegInsertionSideV3Policy

    expert, peg = SawyerPegInsertionSideV3Policy(), table_peg
    peg.reset(seed=0)
    goal = peg.reset()[1]["goal"]
    while _band(goal, "table") != (1, 0):  # nearest box: sideways (0.07, 0.08), forward low
        goal = peg.reset()[1]["goal"]
    rewards = []
    for _ in range(40):
        observation = peg.unwrapped._obs.copy()
        observation[-3:] = goal  # the expert reads the goal Meta-World hides from the agent
        rewards.append(peg.step(expert.get_action(observation))[1])
    assert max(rewards) == 1.0 and set(rewards) <= {0.0, 1.0}  # the indicator reward


def test_holding_the_peg_keeps_it_grasped_where_meta_worlds_gripper_drops_it() -> None:
    rng = np.random.default_rng(0)
    lifted = {}
    for hold in (True, False):
        env, spec = make_env("sawyer_peg", seed=0, hold_peg=hold)
        assert spec.action_dim == (3 if hold else 4)
        still_up = []
        for _ in range(6):
            env.reset()
            for _ in range(40):
                obs, *_ = env.step(rng.uniform(-1, 1, spec.action_dim).astype(np.float32))
            still_up.append(obs[6] > 0.1)  # peg_z: lifted, or fallen to the table (0.015)
        lifted[hold] = np.mean(still_up)
        env.close()
    assert lifted[True] == 1.0 and lifted[False] < 1.0, lifted


def test_reach_goal_follows_the_schedule_and_reward_is_the_distance() -> None:
    env, _ = make_env("sawyer_reach", seed=0)
    infos = [env.reset(seed=2)[1]] + [env.reset()[1] for _ in range(7)]
    for i in (0, 1, 5, 7):
        expected = (0.1 * math.sin(0.5 * i), 0.75 + 0.1 * abs(math.cos(0.2 * i)), 0.2)
        assert infos[i]["episode"] == i
        np.testing.assert_allclose(infos[i]["goal"], expected)
        assert infos[i]["theta"] == pytest.approx(dict(zip(sw.GOAL_NAMES, expected, strict=True)))
    np.testing.assert_allclose(env.reset(seed=2)[1]["goal"], infos[0]["goal"])
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, reward, *_, info = env.step(rng.uniform(-1, 1, 4))
        assert reward == pytest.approx(-np.linalg.norm(obs[:3] - info["goal"]))
    # The goal is reachable: the oracle controller gets the hand to it.
    for _ in range(50):
        obs, reward, *_ = env.step(env.unwrapped.scripted_action())
    assert reward > -0.02
    env.close()


def test_goal_is_not_in_the_symbolic_observation() -> None:
    env, _ = make_env("sawyer_reach", seed=0)
    first, info0 = env.reset(seed=0)
    second, info1 = env.reset()
    assert not np.allclose(info0["goal"], info1["goal"])
    np.testing.assert_allclose(first, second, atol=1e-6)
    env.close()


def test_pixel_frames_stack_newest_last_and_show_the_box() -> None:
    env, spec = make_env("sawyer_peg", pixels=True, image_size=24, frame_stack=3, seed=0)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == (3, 24, 24, 3) == spec.obs_shape
    assert np.array_equal(obs[0], obs[2]) and obs.std() > 10
    assert info["state"].shape == (18,)
    bands = {_band(info["goal"]): obs[-1]}
    previous = obs
    for _ in range(3):
        obs, *_ = env.step(env.unwrapped.scripted_action())
        assert np.array_equal(obs[:-1], previous[1:])
        assert np.array_equal(env.render(), obs[-1])
        previous = obs
    while len(bands) < 2:  # the start is goal-independent: only the box moves between these
        obs, info = env.reset()
        bands.setdefault(_band(info["goal"]), obs[-1])
    first, second = (frame.astype(int) for frame in bands.values())
    assert np.abs(first - second).sum(axis=-1).astype(bool).mean() > 0.02
    env.close()


def test_live_envs_render_their_own_scenes_and_close_alone() -> None:
    envs = [make_env("sawyer_peg", pixels=True, image_size=16, frame_stack=1)[0] for _ in range(2)]
    frames = [env.reset(seed=seed)[0][-1] for env, seed in zip(envs, (0, 1), strict=True)]
    while _band(envs[1].unwrapped._goal) == _band(envs[0].unwrapped._goal):
        frames[1] = envs[1].reset()[0][-1]
    assert not np.array_equal(*frames)
    envs[0].close()
    envs[0].close()  # idempotent
    assert np.array_equal(envs[1].render(), frames[1]) and frames[1].std() > 10
    # Meta-World's own renderer never opened a GL context.
    assert envs[1].unwrapped._mw.mujoco_renderer._viewers == {}
    envs[1].close()


def test_render_options_change_the_picture() -> None:
    frames = []
    for options in ({}, {"fast_render": False}, {"camera": "topview"}):
        env, _ = make_env("sawyer_peg", pixels=True, image_size=16, frame_stack=1, **options)
        frames.append(env.reset(seed=0)[0][-1])
        env.close()
    assert not np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[0], frames[2])
