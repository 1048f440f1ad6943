"""`gym:ID` tasks: any gymnasium env with a Box observation, in symbolic mode.

Such an env has no known change factor: `info["theta"]` is empty, the spec is `stationary`, and
FANS-RL learns its latent θ all the same. `--env-module MODULE` (in the trainer) imports a module
first so that it can register its own ids.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from pixel_fans.envs.instability import instability_count
from pixel_fans.envs.spec import EnvSpec

DEFAULT_EPISODE_LENGTH = 1000


class GymTask(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Adds the pixel_fans info keys (`theta`, `episode`, `global_step`) to a gymnasium env."""

    def __init__(self, env: gym.Env, seed: int | None) -> None:
        super().__init__(env)
        self.initial_seed = seed
        self.episode = -1
        self.global_step = 0
        self._last_obs = np.zeros(env.observation_space.shape or (), np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and self.episode < 0:
            seed = self.initial_seed
        if seed is not None:
            self.episode, self.global_step = 0, 0
        else:
            self.episode += 1
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = np.asarray(obs, dtype=np.float32)
        return self._last_obs, self._info(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        """As `NonStationaryEnv.step`: a non-finite observation or reward, or MuJoCo's own
        instability flag for a MuJoCo env (a simulator that blew up) ends the episode with reward
        0, the last finite observation and `info["sim_unstable"]`, so the trainer logs it and
        neither non-finite values nor MuJoCo's reset state reach replay."""
        data = getattr(self.env.unwrapped, "data", None)
        data = data if isinstance(data, mujoco.MjData) else None
        flagged = instability_count(data)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.global_step += 1
        obs = np.asarray(obs, np.float32)
        reward = float(reward)
        if not (np.all(np.isfinite(obs)) and np.isfinite(reward)) or \
                instability_count(data) > flagged:
            obs, reward, terminated, info = self._last_obs, 0.0, True, {**info,
                                                                       "sim_unstable": True}
        self._last_obs = obs
        return obs, reward, terminated, truncated, self._info(info)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        return {**info, "theta": {}, "episode": self.episode, "global_step": self.global_step}


def make_gym_task(task: str, *, seed: int | None = None, **kwargs: Any) -> tuple[GymTask, EnvSpec]:
    """Build `gym:ID`; errors say what is wrong (unknown id, non-Box spaces)."""
    env_id = task.split(":", 1)[1]
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as error:
        raise ValueError(f"{task}: {error}; register it first (e.g. with --env-module)") from error
    except TypeError as error:  # an argument the env's constructor does not take
        raise ValueError(f"{task}: {error}; check --task-options") from error
    obs_space, action_space = env.observation_space, env.action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        env.close()
        raise ValueError(f"{task}: observation space {obs_space} is not a flat Box; "
                         "only vector observations train in symbolic mode")
    if not isinstance(action_space, gym.spaces.Box):
        env.close()
        raise ValueError(f"{task}: action space {action_space} is not a Box; SAC needs "
                         "continuous actions")
    wrapped = GymTask(env, seed)
    wrapped.observation_space = gym.spaces.Box(obs_space.low.astype(np.float32),
                                               obs_space.high.astype(np.float32), dtype=np.float32)
    length = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else None
    dim = int(obs_space.shape[0])
    spec = EnvSpec(
        task=task,
        pixels=False,
        obs_shape=(dim,),
        state_dim=dim,
        state_names=tuple(f"s{i}" for i in range(dim)),
        action_dim=int(np.prod(action_space.shape)),
        action_low=float(np.min(action_space.low)),
        action_high=float(np.max(action_space.high)),
        episode_length=length or DEFAULT_EPISODE_LENGTH,
        theta_s_names=(),
        theta_r_names=(),
        change_kind="stationary",
        change_interval=length or DEFAULT_EPISODE_LENGTH,
    )
    return wrapped, spec
