"""`NonStationaryEnv`: the gymnasium env every task builds on.

It owns what all tasks share: the non-stationary process (episode index, global step, the true
change factors and the RNG that draws them), truncation at the episode length, symbolic or
stacked-pixel observations, and the gymnasium contract. A task subclass supplies the simulator
through five hooks: `_reset_sim`, `_apply_theta`, `_step_sim`, `_state` and `_render_frame`
(and `_mujoco_data`, so MuJoCo's own instability flag ends an episode as a non-finite state does).

Seeding: `reset(seed=s)` restarts the whole process at episode 0, global step 0, and derives two
generators from `s`: `self.np_random` (simulator noise) and a separate factor RNG (random change
factors), so a seed reproduces the factor sequence whatever the simulator draws. A plain
`reset()` advances to the next episode. `state_dict()` / `load_state_dict()` save and restore the
process for checkpoints; a restored env continues with the next episode at its next `reset()`.

For analysis, `hold_factors({"wind": 20.0})` pins factors at values of one's choosing: they
override the schedule from the next `reset()` on, through every change point, until
`hold_factors({})`. Held values are not part of `state_dict()`: training never holds a factor.

`info["theta"]` returned with o_t holds the factors the next `step(a_t)` runs under: a change
point at global step t is applied at the end of the step that reaches t, before o_t is observed,
so an Oracle given the θ of o_t's info acts on the factors its action meets.

Stepping an episode that has ended (terminated or truncated) raises `EpisodeEnded` until the
next `reset()`: an episode never runs past its length unnoticed.

Pixel observations are uint8 `(k, H, W, 3)`: the last k frames, newest last; at reset the first
frame fills the stack.
"""

from __future__ import annotations

import abc
import collections
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import mujoco
import numpy as np

from pixel_fans.envs.instability import instability_count
from pixel_fans.envs.rendering import MujocoScene
from pixel_fans.envs.schedules import FactorSchedule, restore_rng, rng_state
from pixel_fans.envs.spec import EnvSpec

STATE_VERSION = 1
_FACTOR_STREAM = 0xFAC7  # spawn key separating the factor RNG from the simulator RNG


class EpisodeEnded(RuntimeError):
    """`step()` after the episode terminated or was truncated, before `reset()`."""


def check_not_ended(ended: bool) -> None:
    """Raise `EpisodeEnded` when the last step ended the episode (gymnasium's order: reset,
    steps to the end, reset)."""
    if ended:
        raise EpisodeEnded("step() after the episode ended (terminated or truncated); call "
                           "reset() first")


class NonStationaryEnv(gym.Env[np.ndarray, np.ndarray], abc.ABC):
    """Base class of every pixel_fans task (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 (gymnasium's)

    #: One name per dimension of `_state()`; subclasses set it.
    state_names: tuple[str, ...] = ()
    #: Seed used by the first `reset()` when it is given none (`make_env(seed=...)` sets it).
    initial_seed: int | None = None

    def __init__(
        self,
        *,
        schedules: tuple[FactorSchedule, ...],
        theta_s_names: tuple[str, ...],
        theta_r_names: tuple[str, ...],
        episode_length: int,
        action_space: gym.spaces.Box,
        pixels: bool = False,
        image_size: int = 64,
        frame_stack: int = 4,
        render_mode: str | None = "rgb_array",
    ) -> None:
        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        if pixels and (image_size < 1 or frame_stack < 1):
            raise ValueError(
                f"pixels need image_size >= 1 and frame_stack >= 1, got {image_size}, {frame_stack}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        names = [name for schedule in schedules for name in schedule.names]
        if sorted(names) != sorted(theta_s_names + theta_r_names):
            raise ValueError(f"schedules give {names}, θ names are {theta_s_names + theta_r_names}")
        self.schedules = schedules
        self.theta_s_names = theta_s_names
        self.theta_r_names = theta_r_names
        self.episode_length = episode_length
        self.pixels = pixels
        self.image_size = image_size if pixels else 0
        self.frame_stack = frame_stack if pixels else 1
        self.render_image_size = image_size
        self.render_mode = render_mode
        self.action_space: gym.spaces.Box = action_space
        if pixels:
            shape = (frame_stack, image_size, image_size, 3)
            self.observation_space = gym.spaces.Box(0, 255, shape, np.uint8)
        else:
            dim = len(self.state_names)
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)

        self.episode = -1
        self.global_step = 0
        self.episode_step = 0
        self._ended = False
        self.theta: dict[str, float] = {}
        self._held: dict[str, float] = {}
        self._factor_rng: np.random.Generator | None = None
        self._frames: collections.deque[np.ndarray] = collections.deque(maxlen=self.frame_stack)
        self._last_obs: np.ndarray = np.zeros(self.observation_space.shape or (),
                                              self.observation_space.dtype)

    # --- hooks a task implements -------------------------------------------------------------

    @abc.abstractmethod
    def _reset_sim(self, rng: np.random.Generator) -> None:
        """Reset the simulator for a new episode; `self.theta` already holds its factors."""

    @abc.abstractmethod
    def _apply_theta(self, theta: Mapping[str, float]) -> None:
        """Put the factors into the simulator (after `_reset_sim`, and at each change point)."""

    @abc.abstractmethod
    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        """Advance one env step; return the reward and task info (e.g. `goal`, `success`)."""

    @abc.abstractmethod
    def _state(self) -> np.ndarray:
        """The symbolic state, shape `(len(state_names),)`."""

    @abc.abstractmethod
    def _render_frame(self, image_size: int) -> np.ndarray:
        """The current scene as uint8 `(image_size, image_size, 3)`."""

    def _terminated(self) -> bool:
        """Whether the step just taken ended the episode for real (a fall, say); default never."""
        return False

    def mujoco_scene(self) -> MujocoScene | None:
        """The MuJoCo model behind the env, for the bare-MuJoCo benchmark (None: not MuJoCo)."""
        return None

    def _mujoco_data(self) -> mujoco.MjData | None:
        """The MuJoCo data the env steps, whose warnings flag instability (None: not MuJoCo)."""
        return None

    def _task_info(self) -> dict[str, Any]:
        """Extra info after reset (e.g. `goal`); default none."""
        return {}

    # --- gymnasium API -------------------------------------------------------------------------

    def hold_factors(self, values: Mapping[str, float]) -> None:
        """Pin these true factors from the next `reset()` on (see the module docstring)."""
        names = self.theta_s_names + self.theta_r_names
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(f"no change factor {', '.join(unknown)} in this task; its factors "
                             f"are {', '.join(names) or 'none'}")
        self._held = {name: float(value) for name, value in values.items()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and self._factor_rng is None and self.initial_seed is not None:
            seed = self.initial_seed
        super().reset(seed=seed)
        if seed is not None or self._factor_rng is None:
            entropy = seed if seed is not None else np.random.SeedSequence().entropy
            sequence = np.random.SeedSequence(entropy, spawn_key=(_FACTOR_STREAM,))
            self._factor_rng = np.random.default_rng(sequence)
            self.episode, self.global_step = 0, 0
        else:
            self.episode += 1
        self.episode_step = 0
        self._ended = False
        self.theta = {}
        for schedule in self.schedules:
            self.theta.update(schedule(self.episode, self.global_step, self._factor_rng))
        self.theta.update(self._held)
        self._reset_sim(self.np_random)
        self._apply_theta(self.theta)
        info = self._task_info()
        self._last_obs = self._observe(new_episode=True)
        return self._last_obs, self._info(info)

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._factor_rng is None:
            raise RuntimeError("call reset() before step()")
        check_not_ended(self._ended)
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_space.shape}")
        action = np.clip(action, self.action_space.low, self.action_space.high)
        flagged = instability_count(self._mujoco_data())
        reward, info = self._step_sim(action)
        self.global_step += 1
        self.episode_step += 1
        state = self._state()
        terminated = self._terminated()
        unstable = (not np.all(np.isfinite(state)) or not np.isfinite(reward)
                    or instability_count(self._mujoco_data()) > flagged)
        if unstable:
            # A simulator instability ends the episode; the trainer logs it and goes on. The
            # last finite observation stands in, so nothing non-finite (nor MuJoCo's reset
            # state) reaches replay or a loss.
            terminated, reward = True, 0.0
            info["sim_unstable"] = True
        truncated = self.episode_step >= self.episode_length
        self._ended = terminated or truncated
        if not (terminated or truncated) and self._update_theta():
            self._apply_theta(self.theta)  # the factors of the next step, reported with o_{t+1}
        obs = self._last_obs if unstable else self._observe(new_episode=False)
        self._last_obs = obs
        return obs, float(reward), terminated, truncated, self._info(info)

    def render(self) -> np.ndarray:
        """The current frame at the env's image size (64 in symbolic mode)."""
        return self._render_frame(self.render_image_size)

    # --- the non-stationary process --------------------------------------------------------------

    def _update_theta(self) -> bool:
        assert self._factor_rng is not None
        changed = False
        for schedule in self.schedules:
            if schedule.changes_at(self.global_step, episode_start=False):
                self.theta.update(schedule(self.episode, self.global_step, self._factor_rng))
                changed = True
        self.theta.update(self._held)
        return changed

    def state_dict(self) -> dict[str, Any]:
        """The process state (episode, step, factors, RNGs) as plain Python values."""
        if self._factor_rng is None:
            raise RuntimeError("reset() the env before saving its state")
        return {
            "version": STATE_VERSION,
            "episode": self.episode,
            "global_step": self.global_step,
            "theta": dict(self.theta),
            "factor_rng": rng_state(self._factor_rng),
            "np_random": rng_state(self.np_random),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`; the next `reset()` (without a seed) starts the next episode."""
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"env state version {state.get('version')}, expected {STATE_VERSION}")
        self.episode = int(state["episode"])
        self.global_step = int(state["global_step"])
        self.theta = {k: float(v) for k, v in state["theta"].items()}
        self._factor_rng = restore_rng(state["factor_rng"])
        self._np_random = restore_rng(state["np_random"])

    # --- observations --------------------------------------------------------------------------

    def _observe(self, new_episode: bool) -> np.ndarray:
        if not self.pixels:
            return np.asarray(self._state(), dtype=np.float32)
        frame = self._render_frame(self.image_size)
        if new_episode:
            self._frames.clear()
            self._frames.extend([frame] * self.frame_stack)
        else:
            self._frames.append(frame)
        return np.stack(self._frames)

    def _info(self, extra: dict[str, Any]) -> dict[str, Any]:
        info = {
            "theta": dict(self.theta),
            "episode": self.episode,
            "global_step": self.global_step,
            **extra,
        }
        if self.pixels:
            info["state"] = np.asarray(self._state(), dtype=np.float32)
        return info

    def make_spec(self, task: str) -> EnvSpec:
        """The `EnvSpec` of this env under registry name `task`."""
        assert isinstance(self.action_space, gym.spaces.Box)
        kinds = {schedule.kind for schedule in self.schedules} - {"stationary"}
        kind = kinds.pop() if len(kinds) == 1 else ("mixed" if kinds else "stationary")
        intervals = [s.interval for s in self.schedules if s.kind == "within_episode"]
        interval = {
            "continuous": 1,
            "within_episode": min(intervals) if intervals else self.episode_length,
        }.get(kind, self.episode_length)
        return EnvSpec(
            task=task,
            pixels=self.pixels,
            obs_shape=tuple(self.observation_space.shape or ()),
            state_dim=len(self.state_names),
            state_names=self.state_names,
            action_dim=int(np.prod(self.action_space.shape)),
            action_low=float(np.min(self.action_space.low)),
            action_high=float(np.max(self.action_space.high)),
            episode_length=self.episode_length,
            theta_s_names=self.theta_s_names,
            theta_r_names=self.theta_r_names,
            change_kind=kind,
            change_interval=interval,
            image_size=self.image_size,
            frame_stack=self.frame_stack,
        )
