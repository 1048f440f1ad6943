"""pixel_fans: FANS-RL (Factored Adaptation for Non-Stationary RL), centred on raw pixels."""

__version__ = "0.1.0"
