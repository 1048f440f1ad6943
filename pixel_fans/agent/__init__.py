"""The agent (`Agent`: FANS-RL, SAC and the Oracle), its parts, and the replay that feeds it."""

from pixel_fans.agent.fans import AGENT_PARTS, Agent, AgentConfig, PolicyConfig, PolicyNotStarted
from pixel_fans.agent.perception import Percept, Perception, change_point
from pixel_fans.agent.replay import DEFAULT_CAPACITY, ReplayBuffer
from pixel_fans.agent.sac import SAC, SACBatch, SACConfig

__all__ = ["AGENT_PARTS", "DEFAULT_CAPACITY", "SAC", "Agent", "AgentConfig", "Percept",
           "Perception", "PolicyConfig", "PolicyNotStarted", "ReplayBuffer", "SACBatch",
           "SACConfig", "change_point"]
