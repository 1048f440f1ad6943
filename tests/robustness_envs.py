"""Two small gymnasium envs that fail the way real simulators and sensors do, for
tests/run/test_robustness.py; imported by the trainer with `--env-module robustness_envs`.

- `RobustnessTest/StiffSpring-v0`: a mass on a spring integrated with explicit Euler. The spring
  is soft in most episodes, but every third one it is so stiff (dt·√k ≈ 5e28) that the amplitude
  grows by that factor each step and overflows to inf within two steps: the blow-up of an explicit
  integrator whose step is far too large for the stiffness.
- `RobustnessTest/SaturatingSensor-v0`: a stable system whose first sensor breaks after
  `break_after` steps and reads 1e30 from then on, a finite value so large that every loss that
  squares it overflows float32.
- `StiffSpringTask`: the stiff spring as a pixel_fans `NonStationaryEnv` (the stiffness its change
  factor, pixels drawn with numpy), for the base class's own instability handling.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.schedules import ACROSS_EPISODE, FactorSchedule

EPISODE_LENGTH = 20
DT = 0.05
STIFF_EVERY = 3
STIFF, SOFT = 1e60, 1.0
SATURATED = 1e30


class StiffSpring(gym.Env[np.ndarray, np.ndarray]):
    """State (position, velocity); the action is a force in [-1, 1]; reward −position²."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self) -> None:
        self.resets = 0
        self.stiffness = SOFT
        self.x = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.resets += 1
        self.stiffness = STIFF if self.resets % STIFF_EVERY == 0 else SOFT
        self.x = self.np_random.uniform(-1.0, 1.0, 2)
        return self.x.astype(np.float32), {"stiffness": self.stiffness}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        force = float(np.clip(np.nan_to_num(np.asarray(action, np.float64))[0], -1.0, 1.0))
        position, velocity = self.x
        with np.errstate(over="ignore", invalid="ignore"):
            self.x = np.array([position + DT * velocity,
                               velocity + DT * (force - self.stiffness * position)])
            obs = self.x.astype(np.float32)
            reward = float(-self.x[0] ** 2)
        return obs, reward, False, False, {"stiffness": self.stiffness}


class SaturatingSensor(gym.Env[np.ndarray, np.ndarray]):
    """A damped 2-D system driven by the action; sensor 0 reads `SATURATED` once broken."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, break_after: int = 60) -> None:
        self.break_after = break_after
        self.steps = 0
        self.x = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-1.0, 1.0, 2)
        return self._read(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        force = float(np.clip(np.nan_to_num(np.asarray(action, np.float64))[0], -1.0, 1.0))
        self.steps += 1
        self.x = 0.9 * self.x + 0.1 * force
        return self._read(), float(-np.sum(self.x ** 2)), False, False, {}

    def _read(self) -> np.ndarray:
        obs = self.x.astype(np.float32)
        if self.steps >= self.break_after:
            obs[0] = SATURATED
        return obs


class StiffSpringTask(NonStationaryEnv):
    """`StiffSpring` on the pixel_fans base class; θ^s = log10 of the stiffness, per episode."""

    state_names = ("position", "velocity")

    def __init__(self, *, pixels: bool = False, image_size: int = 16, frame_stack: int = 2
                 ) -> None:
        schedule = FactorSchedule(
            ("log10_stiffness",), ACROSS_EPISODE,
            lambda i, t, rng: {"log10_stiffness": 60.0 if (i + 1) % STIFF_EVERY == 0 else 0.0},
            "60 every third episode, else 0")
        super().__init__(schedules=(schedule,), theta_s_names=("log10_stiffness",),
                         theta_r_names=(), episode_length=EPISODE_LENGTH,
                         action_space=gym.spaces.Box(-1.0, 1.0, (1,), np.float32),
                         pixels=pixels, image_size=image_size, frame_stack=frame_stack)
        self.x = np.zeros(2)
        self.stiffness = SOFT

    def _reset_sim(self, rng: np.random.Generator) -> None:
        self.x = rng.uniform(-1.0, 1.0, 2)

    def _apply_theta(self, theta: dict[str, float]) -> None:  # type: ignore[override]
        self.stiffness = 10.0 ** theta["log10_stiffness"]

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        position, velocity = self.x
        with np.errstate(over="ignore", invalid="ignore"):
            self.x = np.array([position + DT * velocity,
                               velocity + DT * (float(action[0]) - self.stiffness * position)])
            return float(-self.x[0] ** 2), {}

    def _state(self) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            return self.x.astype(np.float32)

    def _render_frame(self, image_size: int) -> np.ndarray:
        """A bar whose height is the position (clipped); NaN draws as an empty frame."""
        frame = np.zeros((image_size, image_size, 3), np.uint8)
        height = np.nan_to_num(np.clip(self.x[0], -1.0, 1.0) * 0.5 + 0.5) * image_size
        frame[image_size - int(height):, :, 0] = 255
        return frame


for _id, _entry in (("RobustnessTest/StiffSpring-v0", StiffSpring),
                    ("RobustnessTest/SaturatingSensor-v0", SaturatingSensor)):
    if _id not in gym.registry:
        gym.register(_id, entry_point=_entry, max_episode_steps=EPISODE_LENGTH)
