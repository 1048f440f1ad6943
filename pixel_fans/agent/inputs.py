"""What each method's policy sees: the inputs of SAC, built the same way when acting and training.

| method | symbolic task                          | pixel task                              |
| ------ | -------------------------------------- | --------------------------------------- |
| fans   | s^min of the state, θ^min (inferred)   | s^min of the latent state, θ^min        |
| sac    | the state                              | the latent state (no θ)                 |
| oracle | the state and the true θ               | the latent state and the true θ         |

On pixels every method reads the same FN-VAE latent state s_t (the posterior mean of the state
inference network), so the baselines differ from FANS-RL only in the change factors they get:
the comparison the paper makes, without giving FANS a better image encoder. With `no_compact`
FANS sees all of s and θ. States and true θ are standardised with statistics of the
initialisation data (fixed after it, so that replayed inputs keep their meaning) and clipped to
±`input_clip` of them: random episodes cover a narrow band that learned gaits leave far behind.
FANS-RL's inferred θ goes in as the model gives it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Standardizer:
    """x → (x − loc) / scale, per dimension, fitted once."""

    loc: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, values: np.ndarray) -> Standardizer:
        """From `(N, D)` samples; constant dimensions keep scale 1."""
        values = np.asarray(values, np.float64)
        if values.shape[1] == 0:
            return cls(np.zeros(0, np.float32), np.ones(0, np.float32))
        scale = values.std(axis=0)
        return cls(values.mean(axis=0).astype(np.float32),
                   np.where(scale > 1e-6, scale, 1.0).astype(np.float32))

    def __call__(self, values: np.ndarray) -> np.ndarray:
        return ((np.asarray(values, np.float32) - self.loc) / self.scale).astype(np.float32)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"loc": self.loc, "scale": self.scale}

    @classmethod
    def from_state(cls, state: Mapping[str, np.ndarray]) -> Standardizer:
        return cls(np.asarray(state["loc"], np.float32), np.asarray(state["scale"], np.float32))


@dataclass(frozen=True)
class PolicyInputs:
    """Builds `(B, input_dim)` SAC inputs from states, inferred θ and true θ (all `(B, ·)`)."""

    method: str
    """fans, sac or oracle."""
    state_index: tuple[int, ...]
    """State dimensions the policy sees (s^min for FANS, all for the baselines)."""
    theta_s_index: tuple[int, ...]
    """θ^s dimensions FANS sees (θ^min ∩ θ^s); empty for the baselines."""
    theta_r_index: tuple[int, ...]
    """θ^r dimensions FANS sees (θ^min ∩ θ^r); empty for the baselines."""
    state_norm: Standardizer
    """Standardisation of the state (symbolic) or latent state (pixels)."""
    theta_norm: Standardizer
    """Standardisation of the true θ (the Oracle's extra input)."""
    input_clip: float
    """Standardised values are clipped to ±input_clip (0: not clipped)."""

    @property
    def input_dim(self) -> int:
        extra = len(self.theta_norm.loc) if self.method == "oracle" else 0
        return len(self.state_index) + len(self.theta_s_index) + len(self.theta_r_index) + extra

    def __call__(self, state: np.ndarray, theta_s: np.ndarray | None, theta_r: np.ndarray | None,
                 theta_true: np.ndarray) -> np.ndarray:
        parts = [self._clipped(self.state_norm(state))[:, list(self.state_index)]]
        if self.method == "fans":
            assert theta_s is not None and theta_r is not None, "FANS inputs need inferred θ"
            parts += [np.asarray(theta_s, np.float32)[:, list(self.theta_s_index)],
                      np.asarray(theta_r, np.float32)[:, list(self.theta_r_index)]]
        elif self.method == "oracle":
            parts.append(self._clipped(self.theta_norm(theta_true)))
        return np.concatenate(parts, axis=1).astype(np.float32)

    def _clipped(self, standardised: np.ndarray) -> np.ndarray:
        if self.input_clip <= 0:
            return standardised
        return np.clip(standardised, -self.input_clip, self.input_clip)

    def state_dict(self) -> dict[str, object]:
        return {"method": self.method, "state_index": list(self.state_index),
                "theta_s_index": list(self.theta_s_index),
                "theta_r_index": list(self.theta_r_index),
                "state_norm": self.state_norm.state_dict(),
                "theta_norm": self.theta_norm.state_dict()}

    @classmethod
    def from_state(cls, state: Mapping[str, object], input_clip: float) -> PolicyInputs:
        """Rebuilt from `state_dict()`; the clip comes from the run's config."""
        def indices(key: str) -> tuple[int, ...]:
            values = state[key]
            assert isinstance(values, list | tuple)
            return tuple(int(v) for v in values)

        state_norm, theta_norm = state["state_norm"], state["theta_norm"]
        assert isinstance(state_norm, Mapping) and isinstance(theta_norm, Mapping)
        return cls(str(state["method"]), indices("state_index"), indices("theta_s_index"),
                   indices("theta_r_index"), Standardizer.from_state(state_norm),
                   Standardizer.from_state(theta_norm), input_clip)
