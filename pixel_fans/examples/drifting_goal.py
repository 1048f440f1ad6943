"""A non-stationary gymnasium env of one's own: a point pushed towards a goal that moves with
each episode. Train on it with `python -m pixel_fans.train --env-module
pixel_fans.examples.drifting_goal --task gym:DriftingGoal-v0` (add `--pixels` for its frames)."""
import gymnasium as gym
import numpy as np


class DriftingGoal(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 (gymnasium's)
    theta_r_names = ("goal",)  # acts on the reward; other info["theta"] keys act on dynamics

    def __init__(self, render_mode: str | None = "rgb_array") -> None:
        self.render_mode, self.episode = render_mode, -1
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode = 0 if seed is not None else self.episode + 1  # a seed restarts the process
        self.goal = float(np.sin(0.5 * self.episode))  # the change factor, hidden from the agent
        self.x, self.v = float(self.np_random.uniform(-0.5, 0.5)), 0.0
        return self._obs(), {"theta": {"goal": self.goal}}

    def step(self, action):
        self.v = 0.8 * self.v + 0.1 * float(np.clip(action[0], -1.0, 1.0))
        self.x = float(np.clip(self.x + self.v, -1.5, 1.5))
        reward = -abs(self.x - self.goal)
        return self._obs(), reward, False, False, {"theta": {"goal": self.goal}}

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.v], np.float32)

    def render(self) -> np.ndarray:
        frame = np.zeros((32, 32, 3), np.uint8)  # the point as a bar; the goal is not drawn
        frame[8:24, round((self.x + 1.5) / 3.0 * 31)] = 255
        return frame


if "DriftingGoal-v0" not in gym.registry:
    gym.register("DriftingGoal-v0", entry_point=f"{__name__}:DriftingGoal", max_episode_steps=50)
