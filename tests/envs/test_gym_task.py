"""A user's own non-stationary gymnasium env as a task (`gym:ID`, `envs/gym_task.py`): seeded once,
its `info["theta"]` reaching the Oracle, evaluation and the replay, its frames with `--pixels`."""

from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
from run_helpers import debug_config, metrics

from pixel_fans.envs import make_env
from pixel_fans.envs.base import EpisodeEnded
from pixel_fans.examples.drifting_goal import DriftingGoal
from pixel_fans.run.loop import restore_trainer
from pixel_fans.train import run

TASK = "gym:CountingDriftingGoal-v0"


class CountingDriftingGoal(DriftingGoal):
    """The README's example env, counting its resets and its seeded resets per instance."""

    instances: ClassVar[list["CountingDriftingGoal"]] = []

    def __init__(self, render_mode: str | None = "rgb_array") -> None:
        super().__init__(render_mode)
        self.resets, self.seeded = 0, 0
        CountingDriftingGoal.instances.append(self)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        self.resets += 1
        self.seeded += seed is not None
        return super().reset(seed=seed, options=options)


if "CountingDriftingGoal-v0" not in gym.registry:
    gym.register("CountingDriftingGoal-v0", entry_point=CountingDriftingGoal,
                 max_episode_steps=50)


def goal(episode: int) -> float:
    """The example's schedule, written out: sin(0.5 i)."""
    return float(np.sin(0.5 * episode))


@pytest.mark.parametrize("method", ["fans", "oracle"])
def test_a_users_env_runs_on_across_episodes_and_its_theta_reaches_the_run(
        tmp_path: Path, method: str) -> None:
    CountingDriftingGoal.instances.clear()
    run(debug_config(tmp_path, task=TASK, method=method, init_episodes=3, total_steps=150,
                     eval_every=150, eval_episodes=2))
    envs = CountingDriftingGoal.instances
    assert all(env.seeded <= 1 for env in envs)  # at most the first reset of each env is seeded
    trained = max(envs, key=lambda env: env.resets)
    assert trained.resets >= 6 and trained.episode == trained.resets - 1  # the process ran on
    rows = metrics(tmp_path / "run")
    seen = {round(row["theta_true/goal"], 6) for row in rows if "theta_true/goal" in row}
    assert len(seen) >= 3 and seen <= {round(goal(i), 6) for i in range(trained.resets)}
    evaluated = [row for row in rows if "eval/return" in row]
    assert evaluated and ("eval/theta_corr/goal" in evaluated[-1]) == (method == "fans")
    trainer, _ = restore_trainer(tmp_path / "run", "cpu")
    try:
        assert trainer.spec.theta_r_names == ("goal",) and trainer.spec.theta_s_names == ()
        stored = trainer.replay.stored("theta_true")[:, 0]
        assert {round(float(v), 6) for v in stored} <= {round(goal(i), 6)
                                                        for i in range(trained.resets)}
        if method == "oracle":  # the Oracle's inputs: the two states and the goal
            assert trainer.agent.inputs is not None and trainer.agent.inputs.input_dim == 3
            state = trainer.replay.stored("obs")[:1].repeat(2, 0)
            inputs = trainer.agent.inputs(state, None, None, np.array([[goal(0)], [goal(5)]]))
            assert np.array_equal(inputs[0, :2], inputs[1, :2])
            assert inputs[0, 2] != inputs[1, 2]  # the goal is an input, and only the goal
    finally:
        trainer.close()


def test_a_users_env_trains_from_its_frames(tmp_path: Path) -> None:
    summary = run(debug_config(tmp_path, task=TASK, pixels=True, init_episodes=2,
                               total_steps=100, eval_every=0))
    assert "eval/return" in summary
    trainer, _ = restore_trainer(tmp_path / "run", "cpu")
    try:
        assert trainer.spec.pixels and trainer.spec.obs_shape == (2, 16, 16, 3)
        frames = trainer.replay.stored("obs")
        assert frames.dtype == np.uint8 and frames.max() > 0  # the point's bar, area-resized
    finally:
        trainer.close()


def test_gym_frames_follow_the_built_in_contract() -> None:
    env, spec = make_env(TASK, seed=1, pixels=True, image_size=16, frame_stack=3)
    obs, info = env.reset()
    assert obs.shape == spec.obs_shape == (3, 16, 16, 3) and obs.dtype == np.uint8
    assert all(np.array_equal(obs[0], frame) for frame in obs)  # the first frame fills the stack
    assert info["state"].shape == (2,) and info["theta"] == {"goal": 0.0}
    first = obs[-1]
    for _ in range(4):
        pushed, *_ = env.step(np.ones(1, np.float32))
        assert np.array_equal(pushed[:-1], obs[1:])  # newest last: the stack shifts by one
        obs = pushed
    assert not np.array_equal(obs[-1], first)  # the point moved


def test_stepping_an_ended_gym_episode_raises() -> None:
    env, spec = make_env(TASK, seed=1)
    env.reset()
    for _ in range(spec.episode_length):
        *_, truncated, _ = env.step(np.zeros(1, np.float32))
    assert truncated
    with pytest.raises(EpisodeEnded, match="call reset"):
        env.step(np.zeros(1, np.float32))
    env.reset()
    env.step(np.zeros(1, np.float32))  # a reset starts the next episode


class Unrendered(DriftingGoal):
    def render(self) -> None:  # type: ignore[override]
        return None


if "UnrenderedDriftingGoal-v0" not in gym.registry:
    gym.register("UnrenderedDriftingGoal-v0", entry_point=Unrendered, max_episode_steps=50)


def test_pixels_need_an_env_that_renders_frames() -> None:
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        make_env("gym:UnrenderedDriftingGoal-v0", pixels=True)


class StatefulDriftingGoal(DriftingGoal):
    """The example env with `state_dict` / `load_state_dict` of its process."""

    def state_dict(self) -> dict[str, Any]:
        return {"episode": self.episode, "rng": self.np_random.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episode = state["episode"]
        self.np_random.bit_generator.state = state["rng"]


if "StatefulDriftingGoal-v0" not in gym.registry:
    gym.register("StatefulDriftingGoal-v0", entry_point=StatefulDriftingGoal,
                 max_episode_steps=50)


def test_a_stateful_gym_env_resumes_exactly(tmp_path: Path) -> None:
    from pixel_fans.run.config import preset_config, with_values

    options = dict(task="gym:StatefulDriftingGoal-v0", method="oracle", init_episodes=2,
                   total_steps=200, eval_every=100, eval_episodes=2)
    run(debug_config(tmp_path, "straight", **options))
    run(debug_config(tmp_path, "halves", **options), stop_after=100)
    run(with_values(preset_config("debug"), {"resume": str(tmp_path / "halves")}))
    assert metrics(tmp_path / "halves") == metrics(tmp_path / "straight")
