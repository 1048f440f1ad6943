"""`EnvSpec`: what an environment tells the model and the trainer, as a value."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EnvSpec:
    """Shapes, horizon and change factors of one built task.

    `make_env` returns it beside the env so that config is never mutated to carry what only the
    env knows (config is frozen once parsed).
    """

    task: str
    """Registry name of the task (`sawyer_peg`, `gym:Pendulum-v1`, ...)."""
    pixels: bool
    """True when observations are stacked frames, False for symbolic states."""
    obs_shape: tuple[int, ...]
    """Observation shape: `(k, H, W, 3)` uint8 frames (newest last) or `(d,)` float32 state."""
    state_dim: int
    """Dimension of the symbolic state (still reported in `info["state"]` in pixel mode)."""
    state_names: tuple[str, ...]
    """One name per symbolic state dimension, in order (used for labelled graphs)."""
    action_dim: int
    """Dimension of the Box action space; actions lie in [-1, 1] unless `action_low/high` say."""
    action_low: float
    """Lower bound of every action dimension."""
    action_high: float
    """Upper bound of every action dimension."""
    episode_length: int
    """Steps per episode; the env truncates there."""
    theta_s_names: tuple[str, ...]
    """True change factors that act on the dynamics (θ^s), as keys of `info["theta"]`."""
    theta_r_names: tuple[str, ...]
    """True change factors that act on the reward (θ^r), as keys of `info["theta"]`."""
    change_kind: str
    """`continuous`, `within_episode`, `across_episode` or `stationary` (see `schedules`)."""
    change_interval: int
    """Global steps between change points (1 for continuous; the episode length across episodes)."""
    image_size: int = 0
    """Square frame size in pixels (0 in symbolic mode)."""
    frame_stack: int = 1
    """Frames stacked in one pixel observation (1 in symbolic mode)."""

    @property
    def theta_names(self) -> tuple[str, ...]:
        """All true change factors, θ^s first."""
        return self.theta_s_names + self.theta_r_names
