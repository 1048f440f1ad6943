"""A task's non-stationary process as a value: for checkpoints, and for the evaluation env.

Built-in tasks (`NonStationaryEnv`) always save their process (episode, step, factors, RNGs);
a `gym:` task saves its counters, and its env's process where that env has a `state_dict()` of
its own (`gym_task.py`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.gym_task import GymTask


def process_state(env: gym.Env) -> dict[str, Any] | None:
    """`env`'s process for a checkpoint (None: an env of neither kind)."""
    if isinstance(env.unwrapped, NonStationaryEnv):
        return env.unwrapped.state_dict()
    if isinstance(env, GymTask):
        return env.state_dict()
    return None


def load_process_state(env: gym.Env, state: dict[str, Any]) -> None:
    """Restore `process_state(env)`; the next `reset()` starts the next episode."""
    if isinstance(env.unwrapped, NonStationaryEnv):
        env.unwrapped.load_state_dict(state)
    elif isinstance(env, GymTask):
        env.load_state_dict(state)


def share_process(source: gym.Env, target: gym.Env) -> None:
    """Put `source`'s process into `target` where it can be restored whole, so that `target`
    faces the factors `source` is about to (a gym env without its own state keeps its own)."""
    if isinstance(target.unwrapped, NonStationaryEnv) or (
            isinstance(target, GymTask) and target.stateful):
        state = process_state(source)
        if state is not None:
            load_process_state(target, state)
