"""The run layer: config and flags, set-up checks, the training loop, evaluation, checkpoints,
interrupts and logging. It drives an agent over an env; viz reaches it only through a logger
sink."""
