"""The policy learner (SAC on a vector input) and the replay buffer that feeds it and the model."""

from pixel_fans.agent.replay import DEFAULT_CAPACITY, ReplayBuffer
from pixel_fans.agent.sac import SAC, SACBatch, SACConfig

__all__ = ["DEFAULT_CAPACITY", "SAC", "ReplayBuffer", "SACBatch", "SACConfig"]
