"""Change schedules: the true change factors θ*(i, t) of appendix C, as values.

A `FactorSchedule` gives a group of factors as a function of the episode index `i` and the global
step `t` (steps since the process started, never reset per episode). Its `kind` says when the env
asks for a new value:

- `across_episode`: once at each reset (the change point is the episode start);
- `within_episode`: at each reset and whenever `t % interval == 0`;
- `continuous`: before every step.

Within-episode formulas such as 10 + 10 sin(0.4 ⌊t/10⌋) are read with the global `t`, as Alg. A2
indexes change points by the global step `n·H + t`; with episode lengths that are multiples of
the interval the change points also fall at the same place in every episode.

Random factors (a disabled joint, a goal drawn from bands) take the env's own factor RNG, so a
seed reproduces the whole sequence.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

CONTINUOUS = "continuous"
WITHIN_EPISODE = "within_episode"
ACROSS_EPISODE = "across_episode"
STATIONARY = "stationary"
CHANGE_KINDS = (CONTINUOUS, WITHIN_EPISODE, ACROSS_EPISODE, STATIONARY)

Sampler = Callable[[int, int, np.random.Generator], Mapping[str, float]]


@dataclass(frozen=True)
class FactorSchedule:
    """A group of change factors that change together."""

    names: tuple[str, ...]
    """Keys the factors get in `info["theta"]`."""
    kind: str
    """One of `CHANGE_KINDS`."""
    sample: Sampler
    """`(episode i, global step t, rng) -> {name: value}`."""
    formula: str
    """The formula as text, for `python -m pixel_fans.envs` and the docs."""
    interval: int = 1
    """Global steps between change points (within-episode schedules only)."""

    def __post_init__(self) -> None:
        if self.kind not in CHANGE_KINDS:
            raise ValueError(f"unknown change kind {self.kind!r}; use one of {CHANGE_KINDS}")
        if self.interval < 1:
            raise ValueError(f"interval must be >= 1, got {self.interval}")

    def changes_at(self, step: int, episode_start: bool) -> bool:
        """Whether global step `step` is a change point of this schedule."""
        if self.kind == CONTINUOUS:
            return True
        if self.kind == WITHIN_EPISODE:
            return episode_start or step % self.interval == 0
        return episode_start

    def __call__(self, episode: int, step: int, rng: np.random.Generator) -> dict[str, float]:
        values = {name: float(v) for name, v in self.sample(episode, step, rng).items()}
        if set(values) != set(self.names):
            raise ValueError(f"schedule returned {sorted(values)}, expected {sorted(self.names)}")
        return values


def constant(name: str, value: float) -> FactorSchedule:
    """A factor that never changes (a fixed target speed, say)."""
    return FactorSchedule((name,), STATIONARY, lambda i, t, rng: {name: value}, f"{name} = {value}")


# --- appendix C formulas ------------------------------------------------------------------------


def wind_continuous(t: int) -> float:
    """C.1 continuous: f^w_t = 10 + 10 sin(0.005 t)."""
    return 10.0 + 10.0 * math.sin(0.005 * t)


def wind_across_sine(i: int) -> float:
    """C.1 across-episode (a): f^w = 10 + 10 sin(0.5 i)."""
    return 10.0 + 10.0 * math.sin(0.5 * i)


def wind_across_damping(i: int) -> float:
    """C.1 across-episode (b): f^w = 10 + 3 · 1.01^(−⌈i/10⌉) sin(0.5 i)."""
    return 10.0 + 3.0 * 1.01 ** (-math.ceil(i / 10)) * math.sin(0.5 * i)


def wind_across_linear(i: int) -> float:
    """C.1 across-episode (c): f^w = 5 + 0.02 |i − 1500|."""
    return 5.0 + 0.02 * abs(i - 1500)


def wind_within(t: int) -> float:
    """C.1 within-episode: f^w = 10 + 10 sin(0.4 ⌊t/10⌋)."""
    return 10.0 + 10.0 * math.sin(0.4 * (t // 10))


def cheetah_target_speed(i: int) -> float:
    """C.1 reward change: v_g = 1.5 + 1.5 sin(0.2 i)."""
    return 1.5 + 1.5 * math.sin(0.2 * i)


def cheetah_wind_and_speed(i: int, degree: float) -> tuple[float, float]:
    """C.1 both: f_w = 10 + 10 sin(w i), v_g = 1.5 + 1.5 sin(w i), w the non-stationary degree."""
    return 10.0 + 10.0 * math.sin(degree * i), 1.5 + 1.5 * math.sin(degree * i)


def reach_goal_offset(i: int) -> tuple[float, float, float]:
    """C.2: s^g_i = [0.1 |cos(0.2 i)|, 0.1 sin(0.5 i), 0.2] (an offset; see `envs/sawyer.py`)."""
    return 0.1 * abs(math.cos(0.2 * i)), 0.1 * math.sin(0.5 * i), 0.2


def minitaur_mass_continuous(t: int) -> float:
    """C.3 continuous: m_t = 1.0 + 0.75 sin(0.005 t)."""
    return 1.0 + 0.75 * math.sin(0.005 * t)


def minitaur_mass_within(t: int) -> float:
    """C.3 within-episode: m_t = 1.0 + 0.75 sin(0.3 ⌊t/20⌋)."""
    return 1.0 + 0.75 * math.sin(0.3 * (t // 20))


def minitaur_mass_and_speed(i: int) -> tuple[float, float]:
    """C.3 both: m_i = 1.0 + 0.5 sin(0.5 i), s_v = 0.3 + 0.2 sin(0.5 i)."""
    return 1.0 + 0.5 * math.sin(0.5 * i), minitaur_speed(i)


def minitaur_speed(i: int) -> float:
    """s_v = 0.3 + 0.2 sin(0.5 i): C.3 gives the target speed only in its R+D row; the
    speed-only task (Fig. A3(b), A5(h)) takes the same schedule."""
    return 0.3 + 0.2 * math.sin(0.5 * i)


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """A JSON-able snapshot of a generator (for checkpoints)."""
    return dict(rng.bit_generator.state)


def restore_rng(state: Mapping[str, Any]) -> np.random.Generator:
    """The inverse of `rng_state`."""
    bit_generator = getattr(np.random, state["bit_generator"])()
    bit_generator.state = dict(state)
    return np.random.Generator(bit_generator)
