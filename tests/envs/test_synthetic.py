"""The synthetic factored non-stationary MDP: its transition and reward respect the known graph."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pixel_fans.envs import make_env
from pixel_fans.envs.base import EpisodeEnded

TASK = "synthetic_fnmdp"
KEYS = {"s->s", "a->s", "theta_s->s", "s->r", "a->r", "theta_s->theta_s", "theta_r->theta_r"}


def _noise_free(**options):
    env, _ = make_env(TASK, seed=0, noise_std=0.0, reward_noise_std=0.0, **options)
    return env.unwrapped


def _next_after(env, state: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, float]:
    """One real env step from `state`: the next state and the reward."""
    env.set_state(state)
    obs, reward, *_ = env.step(action.astype(np.float32))
    return obs.astype(np.float64), reward


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("pixels", [False, True])
def test_env_checker_passes(pixels: bool) -> None:
    env, spec = make_env(TASK, pixels=pixels, image_size=32, frame_stack=2, seed=0)
    check_env(env, skip_render_check=False)
    assert spec.obs_shape == ((2, 32, 32, 3) if pixels else (6,))
    assert spec.action_dim == 2 and spec.episode_length == 50
    assert spec.theta_s_names == ("theta_s0",) and spec.theta_r_names == ("theta_r",)


def test_true_graph_and_hand_computed_compact_set() -> None:
    env = _noise_free()
    graph = env.true_graph()
    assert set(graph) == KEYS
    shapes = {"s->s": (6, 6), "a->s": (6, 2), "theta_s->s": (6, 1), "s->r": (1, 6),
              "a->r": (1, 2), "theta_s->theta_s": (1, 1), "theta_r->theta_r": (1, 1)}
    assert {key: value.shape for key, value in graph.items()} == shapes
    assert all(set(np.unique(value)) <= {0, 1} for value in graph.values())
    # Reward parents s0, s3; s0 <- s1 <- s4; s2 and s5 only feed each other and s2 <- s0.
    # By hand: s0, s3 (direct), s1 (s1 -> s0), s4 (s4 -> s1 -> s0): {0, 1, 3, 4}.
    assert np.flatnonzero(graph["s->r"][0]).tolist() == [0, 3]
    assert graph["s->s"][0, 1] == graph["s->s"][1, 4] == 1 and graph["s->s"][0, 4] == 0
    assert env.true_s_min() == (0, 1, 3, 4)
    assert graph["s->s"].diagonal().sum() == 5  # self-edges on most dims


@pytest.mark.parametrize("options", [{}, {"state_dim": 5, "action_dim": 3, "theta_s_dim": 2}])
def test_transition_and_reward_read_only_their_parents(options: dict) -> None:
    """Perturbing a non-parent leaves a child's next state (and the reward) exactly unchanged;
    perturbing a parent changes it. Checked through real noise-free env steps."""
    env = _noise_free(**options)
    env.reset(seed=1)
    graph = env.true_graph()
    d, m = graph["a->s"].shape
    rng = np.random.default_rng(0)
    for _ in range(3):
        state, action = rng.uniform(-0.8, 0.8, d), rng.uniform(-0.8, 0.8, m)
        base, base_r = _next_after(env, state, action)
        for j in range(d):
            moved, moved_r = _next_after(env, state + np.eye(d)[j] * 0.7, action)
            np.testing.assert_array_equal(moved != base, graph["s->s"][:, j].astype(bool))
            assert (moved_r != base_r) == bool(graph["s->r"][0, j])
        for k in range(m):
            pushed = action.copy()
            pushed[k] = 0.95 if action[k] < 0.2 else -0.95  # |a_k| changes: a_k² does too
            moved, moved_r = _next_after(env, state, pushed)
            np.testing.assert_array_equal(moved != base, graph["a->s"][:, k].astype(bool))
            assert (moved_r != base_r) == bool(graph["a->r"][0, k])
        theta = np.array([env.theta[n] for n in env.theta_s_names])
        np.testing.assert_allclose(base, env.transition_mean(state, action, theta), atol=1e-6)
        for j in range(len(theta)):
            moved = env.transition_mean(state, action, theta + np.eye(len(theta))[j])
            changed = np.abs(moved - base) > 1e-6
            np.testing.assert_array_equal(changed, graph["theta_s->s"][:, j].astype(bool))


def test_theta_acts_only_on_its_children_across_episodes() -> None:
    env = _noise_free()
    state, action = np.full(6, 0.3), np.array([0.2, -0.4])
    env.reset(seed=0)  # θ^s = sin(0) = 0
    first, _ = _next_after(env, state, action)
    env.reset()  # θ^s = sin(0.5)
    second, _ = _next_after(env, state, action)
    children = env.true_graph()["theta_s->s"][:, 0].astype(bool)
    np.testing.assert_array_equal(second != first, children)


def test_theta_follows_its_formulas_across_resets() -> None:
    env, _ = make_env(TASK, seed=0)
    infos = [env.reset(seed=4)[1]] + [env.reset()[1] for _ in range(7)]
    for i, info in enumerate(infos):
        assert info["episode"] == i
        assert info["theta"]["theta_s0"] == pytest.approx(np.sin(0.5 * i))
        assert info["theta"]["theta_r"] == pytest.approx(np.cos(0.3 * i))
    env, _ = make_env(TASK, seed=0, theta_s_dim=2)
    info = env.reset(seed=0)[1]
    for _ in range(3):
        info = env.reset()[1]
    assert info["theta"]["theta_s1"] == pytest.approx(np.sin(0.5 * 3 + 1))


def test_reward_tracks_a_theta_r_target() -> None:
    env = _noise_free()
    env.reset(seed=0)
    s, a = np.zeros(6), np.zeros(2)
    assert env.reward_mean(s, a, np.zeros(1)) == pytest.approx(0.0)
    assert env.reward_mean(s, a, np.ones(1)) < 0  # θ^r moves the target away from 0
    batch = env.reward_mean(np.zeros((4, 6)), np.ones((4, 2)), np.zeros((4, 1)))
    assert batch.shape == (4,) and np.allclose(batch, -0.1)


def test_same_seed_same_trajectory_and_structure_fixed_across_env_seeds() -> None:
    def run(seed: int, **options) -> np.ndarray:
        env, _ = make_env(TASK, **options)
        rows = [env.reset(seed=seed)[0]]
        actions = np.random.default_rng(5).uniform(-1, 1, (60, 2)).astype(np.float32)
        for action in actions:  # crosses an episode boundary at 50 steps
            obs, reward, terminated, truncated, _ = env.step(action)
            rows.append(np.append(obs, reward))
            if terminated or truncated:
                rows.append(env.reset()[0])
        return np.concatenate([np.ravel(row) for row in rows])

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.allclose(run(3), run(4))
    a, _ = make_env(TASK, seed=0)
    b, _ = make_env(TASK, seed=9)
    c, _ = make_env(TASK, seed=0, structure_seed=1)
    s, act, th = np.full(6, 0.1), np.array([0.5, -0.5]), np.array([0.3])
    np.testing.assert_array_equal(a.unwrapped.transition_mean(s, act, th),
                                  b.unwrapped.transition_mean(s, act, th))
    assert not np.allclose(a.unwrapped.transition_mean(s, act, th),
                           c.unwrapped.transition_mean(s, act, th))
    np.testing.assert_array_equal(a.unwrapped.true_graph()["s->s"],
                                  c.unwrapped.true_graph()["s->s"])


def test_pixels_draw_the_state() -> None:
    env, _ = make_env(TASK, pixels=True, image_size=32, frame_stack=1, seed=0)
    env.reset(seed=0)
    env.unwrapped.set_state(np.full(6, 0.8))
    up = env.unwrapped.render()
    env.unwrapped.set_state(np.full(6, -0.8))
    down = env.unwrapped.render()
    assert up.shape == (32, 32, 3) and up.dtype == np.uint8
    background = up[0, 0].astype(int)

    def drawn(frame: np.ndarray) -> float:
        return float((np.abs(frame.astype(int) - background).sum(-1) > 0).mean())

    # positive bars fill the upper half, negative ones the lower half
    assert drawn(up[:16]) > 0.4 and drawn(up[17:]) == 0.0
    assert drawn(down[17:]) > 0.4 and drawn(down[:16]) == 0.0
    assert env.unwrapped._render_frame(7).shape == (7, 7, 3)


def test_stepping_past_the_end_raises_until_the_next_reset() -> None:
    env, spec = make_env("synthetic_fnmdp", seed=0)
    env.reset()
    for _ in range(spec.episode_length):
        *_, truncated, info = env.step(np.zeros(spec.action_dim))
    assert truncated and info["episode"] == 0
    with pytest.raises(EpisodeEnded, match="call reset"):
        env.step(np.zeros(spec.action_dim))
    _, info = env.reset()
    assert info["episode"] == 1  # the next episode, so an across-episode factor changes
    env.step(np.zeros(spec.action_dim))
