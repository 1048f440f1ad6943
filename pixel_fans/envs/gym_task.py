"""`gym:ID` tasks: any gymnasium env with a Box action space, from its states or its pixels.

Seeding, as gymnasium recommends: the env is seeded once, at its first reset (`make_env`'s seed);
every later reset passes `seed=None`, so an env whose seeded reset restarts its process (this
project's own convention, `envs/base.py`) runs on across episodes. A second seed only reaches the
env when a caller passes one.

Change factors: an env that reports `info["theta"]`, a dict of floats with the same keys at every
reset and step, gets them to the Oracle, to evaluation (`eval/theta_corr/<factor>`) and to Rerun
exactly as a built-in task does; the model never reads them. The keys are read once, from a
seeded reset of a separate probe instance. The env may name its reward factors in a class
attribute `theta_r_names` (the rest count as dynamics factors θ^s) and its schedule in
`change_kind` (`across_episode`, the default when it reports factors; `within_episode` with a
`change_interval` in global steps; `continuous`; `stationary`, the default when it reports none).

Pixels (`pixels=True`): the env is made with `render_mode="rgb_array"` (and `width`/`height` at
the image size where its constructor takes them, as gymnasium's MuJoCo envs do); each
observation is its `render()` frame resized to `image_size` square, stacked as the built-in
tasks' are: uint8 `(k, H, W, 3)`, newest last, the first frame filling the stack at a reset. The
env's own observation is kept in `info["state"]`.

Checkpoints: `state_dict()` holds the episode and step counters and, where the env has its own
`state_dict()` / `load_state_dict()` (as the built-in tasks do), the env's process, so that a
resumed run and the evaluation env (which takes the training env's state before each evaluation)
continue it. An env without them restarts from a seed derived from its episode count after a
resume, and is evaluated on a process of its own.

Stepping an episode that has ended (terminated or truncated) without a reset raises, as
gymnasium's order-enforcing wrapper does before the first reset. `--env-module MODULE` (in the
trainer) imports a module first so that it can register its own ids.
"""

from __future__ import annotations

import collections
from typing import Any

import cv2
import gymnasium as gym
import mujoco
import numpy as np

from pixel_fans.envs.base import check_not_ended
from pixel_fans.envs.instability import instability_count
from pixel_fans.envs.schedules import (
    ACROSS_EPISODE,
    CHANGE_KINDS,
    CONTINUOUS,
    STATIONARY,
    WITHIN_EPISODE,
)
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.seeding import derive_seed

DEFAULT_EPISODE_LENGTH = 1000


class GymTask(gym.Wrapper[np.ndarray, np.ndarray, Any, np.ndarray]):
    """A gymnasium env with the pixel_fans info keys (`theta`, `episode`, `global_step`), seeded
    once, and stacked frames in pixel mode (see the module docstring)."""

    def __init__(self, env: gym.Env, seed: int | None, theta_names: tuple[str, ...],
                 pixels: bool = False, image_size: int = 64, frame_stack: int = 4) -> None:
        super().__init__(env)
        self.initial_seed = seed
        self.theta_names = theta_names
        self.pixels = pixels
        self.image_size = image_size
        self.episode = -1
        self.global_step = 0
        self._ended = False
        self._resume_seed: int | None = None
        self._frames: collections.deque[np.ndarray] = collections.deque(maxlen=frame_stack)
        if pixels:
            self.observation_space = gym.spaces.Box(
                0, 255, (frame_stack, image_size, image_size, 3), np.uint8)
        else:
            space = env.observation_space
            assert isinstance(space, gym.spaces.Box)
            self.observation_space = gym.spaces.Box(
                space.low.astype(np.float32), space.high.astype(np.float32), dtype=np.float32)
        self._last_obs = np.zeros(self.observation_space.shape or (), self.observation_space.dtype)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and self.episode < 0:
            seed = self.initial_seed
        if seed is not None:
            self.episode, self.global_step = 0, 0
        else:
            self.episode += 1
            seed, self._resume_seed = self._resume_seed, None
        obs, info = self.env.reset(seed=seed, options=options)
        self._ended = False
        self._last_obs = self._observe(obs, new_episode=True)
        return self._last_obs, self._info(obs, info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        """As `NonStationaryEnv.step`: a non-finite observation or reward, or MuJoCo's own
        instability flag for a MuJoCo env (a simulator that blew up) ends the episode with reward
        0, the last finite observation and `info["sim_unstable"]`, so the trainer logs it and
        neither non-finite values nor MuJoCo's reset state reach replay."""
        check_not_ended(self._ended)
        data = getattr(self.env.unwrapped, "data", None)
        data = data if isinstance(data, mujoco.MjData) else None
        flagged = instability_count(data)
        raw, reward, terminated, truncated, info = self.env.step(action)
        self.global_step += 1
        reward = float(reward)
        unstable = not np.isfinite(reward) or instability_count(data) > flagged or (
            not self.pixels and not np.all(np.isfinite(np.asarray(raw, np.float32))))
        if unstable:
            obs, reward, terminated, info = self._last_obs, 0.0, True, {**info,
                                                                      "sim_unstable": True}
        else:
            obs = self._observe(raw, new_episode=False)
        self._ended = bool(terminated or truncated)
        self._last_obs = obs
        return obs, reward, terminated, truncated, self._info(raw, info)

    @property
    def stateful(self) -> bool:
        """Whether the env saves and restores its own process (`state_dict`)."""
        inner = self.env.unwrapped
        return callable(getattr(inner, "state_dict", None)) and callable(
            getattr(inner, "load_state_dict", None))

    def state_dict(self) -> dict[str, Any]:
        """The counters and, for a stateful env, its process (see the module docstring)."""
        inner: Any = self.env.unwrapped
        return {"episode": self.episode, "global_step": self.global_step,
                "env": inner.state_dict() if self.stateful else None}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore `state_dict()`; the next `reset()` starts the next episode."""
        self.episode, self.global_step = int(state["episode"]), int(state["global_step"])
        inner: Any = self.env.unwrapped
        if state["env"] is not None and self.stateful:
            inner.load_state_dict(state["env"])
        elif self.initial_seed is not None:  # the process cannot be restored: a fresh one
            self._resume_seed = derive_seed(self.initial_seed, f"resume-{self.episode}")

    def _observe(self, raw: Any, new_episode: bool) -> np.ndarray:
        if not self.pixels:
            return np.asarray(raw, dtype=np.float32)
        frame = render_frame(self.env, self.image_size)
        if new_episode:
            self._frames.clear()
            self._frames.extend([frame] * (self._frames.maxlen or 1))
        else:
            self._frames.append(frame)
        return np.stack(self._frames)

    def _info(self, raw: Any, info: dict[str, Any]) -> dict[str, Any]:
        theta = factors_of(info, self.env.spec.id if self.env.spec else "the env")
        if set(theta) != set(self.theta_names):
            raise ValueError(f"info['theta'] has keys {sorted(theta)}, but the env reported "
                             f"{sorted(self.theta_names)} at its first reset; keep the same "
                             "factors at every reset and step")
        extra = {"state": np.asarray(raw, np.float32)} if self.pixels and _is_vector(raw) else {}
        return {**info, **extra, "theta": theta, "episode": self.episode,
                "global_step": self.global_step}


def _is_vector(value: Any) -> bool:
    return isinstance(value, np.ndarray) and value.ndim == 1


def factors_of(info: dict[str, Any], name: str) -> dict[str, float]:
    """`info["theta"]` as `{factor: float}` ({} when absent); a clear error for anything else."""
    theta = info.get("theta", {})
    try:
        return {str(key): float(value) for key, value in dict(theta).items()}
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: info['theta'] must be a dict of floats, got {theta!r}"
                         ) from error


def render_frame(env: gym.Env, image_size: int) -> np.ndarray:
    """The env's `render()` as a uint8 `(image_size, image_size, 3)` frame (resized by area)."""
    frame = env.render()
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[-1] != 3:
        raise ValueError(f"render() gave {type(frame).__name__}, not an RGB array; --pixels "
                         "needs an env that renders render_mode='rgb_array'")
    frame = np.asarray(frame, np.uint8)
    if frame.shape[:2] != (image_size, image_size):
        frame = cv2.resize(frame, (image_size, image_size), interpolation=cv2.INTER_AREA)
    return frame


def _make(env_id: str, task: str, pixels: bool, image_size: int, kwargs: dict[str, Any]
          ) -> gym.Env:
    """`gym.make`, with rgb_array rendering at the image size in pixel mode where it is taken."""
    arguments = {"render_mode": "rgb_array", **kwargs} if pixels else kwargs
    try:
        if pixels:
            try:
                return gym.make(env_id, width=image_size, height=image_size, **arguments)
            except TypeError:
                pass  # no width / height: it renders at its own size, resized after
        return gym.make(env_id, **arguments)
    except gym.error.Error as error:
        raise ValueError(f"{task}: {error}; register it first (e.g. with --env-module)") from error
    except TypeError as error:  # an argument the env's constructor does not take
        raise ValueError(f"{task}: {error}; check --task-options") from error


def _probe(env_id: str, task: str, pixels: bool, image_size: int, kwargs: dict[str, Any],
           seed: int | None) -> dict[str, float]:
    """The factors a seeded reset of a separate instance reports (and, in pixel mode, that it
    renders frames); the task's own env is left unreset."""
    probe = _make(env_id, task, pixels, image_size, kwargs)
    try:
        _, info = probe.reset(seed=seed)
        if pixels:
            try:
                render_frame(probe, image_size)
            except gym.error.Error as error:  # e.g. pygame missing for classic control
                raise ValueError(f"{task}: cannot render ({error}); --pixels needs an env "
                                 "that renders render_mode='rgb_array'") from error
        return factors_of(info, task)
    finally:
        probe.close()


def _schedule(base: gym.Env, task: str, has_factors: bool, length: int) -> tuple[str, int]:
    """(change kind, interval) from the env's `change_kind` / `change_interval` attributes."""
    kind = getattr(base, "change_kind", ACROSS_EPISODE if has_factors else STATIONARY)
    if kind not in CHANGE_KINDS:
        raise ValueError(f"{task}: change_kind {kind!r} is not one of {CHANGE_KINDS}")
    if kind == WITHIN_EPISODE:
        interval = getattr(base, "change_interval", None)
        if not isinstance(interval, int) or interval < 1:
            raise ValueError(f"{task}: change_kind 'within_episode' needs a change_interval "
                             f"attribute (global steps >= 1), got {interval!r}")
        return kind, interval
    return kind, 1 if kind == CONTINUOUS else length


def make_gym_task(task: str, *, seed: int | None = None, pixels: bool = False,
                  image_size: int = 64, frame_stack: int = 4, **kwargs: Any
                  ) -> tuple[GymTask, EnvSpec]:
    """Build `gym:ID`; errors say what is wrong (unknown id, spaces, no rendering)."""
    env_id = task.split(":", 1)[1]
    env = _make(env_id, task, pixels, image_size, kwargs)
    obs_space, action_space = env.observation_space, env.action_space
    flat = isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1
    if not flat and not pixels:
        env.close()
        raise ValueError(f"{task}: observation space {obs_space} is not a flat Box; "
                         "only vector observations train in symbolic mode (or use --pixels)")
    if not isinstance(action_space, gym.spaces.Box):
        env.close()
        raise ValueError(f"{task}: action space {action_space} is not a Box; SAC needs "
                         "continuous actions")
    try:
        theta = _probe(env_id, task, pixels, image_size, kwargs, seed)
        length = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else None
        length = length or DEFAULT_EPISODE_LENGTH
        base = env.unwrapped
        kind, interval = _schedule(base, task, bool(theta), length)
    except ValueError:
        env.close()
        raise
    reward_names = set(getattr(base, "theta_r_names", ()))
    names = tuple(theta)
    wrapped = GymTask(env, seed, names, pixels, image_size, frame_stack)
    dim = int(obs_space.shape[0]) if flat and obs_space.shape else 0
    spec = EnvSpec(
        task=task,
        pixels=pixels,
        obs_shape=tuple(wrapped.observation_space.shape or ()),
        state_dim=dim,
        state_names=tuple(f"s{i}" for i in range(dim)),
        action_dim=int(np.prod(action_space.shape)),
        action_low=float(np.min(action_space.low)),
        action_high=float(np.max(action_space.high)),
        episode_length=length,
        theta_s_names=tuple(name for name in names if name not in reward_names),
        theta_r_names=tuple(name for name in names if name in reward_names),
        change_kind=kind,
        change_interval=interval,
        image_size=image_size if pixels else 0,
        frame_stack=frame_stack if pixels else 1,
    )
    return wrapped, spec
