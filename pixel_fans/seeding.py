"""One `seed_everything`, and per-purpose seeds derived from it (never the global numpy RNG)."""

from __future__ import annotations

import random

import numpy as np
import torch


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, torch (CPU and CUDA) and return the run's root numpy generator."""
    random.seed(seed)
    torch.manual_seed(seed)
    return np.random.default_rng(np.random.SeedSequence(seed))


def derive_seed(seed: int, purpose: str) -> int:
    """A seed for one purpose (`env`, `eval_env`, `replay`, ...), stable across runs."""
    key = [ord(char) for char in purpose]
    return int(np.random.SeedSequence([seed, *key]).generate_state(1)[0])
