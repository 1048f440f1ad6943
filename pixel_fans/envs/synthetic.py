"""A synthetic factored non-stationary MDP with a known sparse graph: the world model's test bench.

On the real tasks nobody knows the true masks; here they are fixed, so a learned C^{s→s}, C^{a→s},
C^{θs→s}, c^{s→r}, c^{a→r} and the compact set s^min can be scored against the truth.

Generative process (the paper's Eq. 1–3; `i` the episode, rows of a mask are children):

    s'_k = tanh( W^s_k · (C^{s→s}_k ⊙ s) + W^a_k · (C^{a→s}_k ⊙ a) + W^θ_k · (C^{θs→s}_k ⊙ θ^s)
                 + b_k ) + σ_s ε,                                       ε ~ N(0, 1)
    r    = −Σ_j c^{s→r}_j (s_j − κ_j θ^r)² − λ Σ_k c^{a→r}_k a_k² + σ_r ε
    θ^s_{j,i} = sin(0.5 i + j),   θ^r_i = cos(0.3 i)                    (once per episode)

The reward asks the reward-parent dimensions to track a θ^r-dependent target at a small action
cost; it is computed from the state before the step and the action, as r_t = h(s_{t−1}, a_{t−1}).
tanh keeps every dimension in (−1 − noise, 1 + noise).

The default graph (d=6, m=2, p=1) is written out below; its compact set is {0, 1, 3, 4}: s1 and
s4 reach the reward only through s0 (s4 → s1 → s0 → r), while s2 and s5 have no path to it.
Other sizes draw a sparse graph from `structure_seed`. Weights always come from `structure_seed`,
so the graph and the functions are the same whatever seed the env is reset with; the initial
state and the noise come from the env's `np_random`.

Pixels draw the state as d vertical bars (height ∝ s_k, one colour per dimension), with numpy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.graph_paths import reward_ancestors
from pixel_fans.envs.schedules import ACROSS_EPISODE, FactorSchedule

# The default graph, rows are children. s->s: self-edges on all but s3, cross edges s1→s0,
# s4→s1, s0→s2, s2→s5. θ^s acts on s0, s2, s4 (s4 has no action parent; θ^s moves it across
# episodes). Rewarded dims: s0, s3.
DEFAULT_S_TO_S = np.array(
    [
        [1, 1, 0, 0, 0, 0],
        [0, 1, 0, 0, 1, 0],
        [1, 0, 1, 0, 0, 0],
        [0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 1, 0],
        [0, 0, 1, 0, 0, 1],
    ]
)
DEFAULT_A_TO_S = np.array([[1, 0], [0, 1], [1, 0], [0, 1], [0, 0], [0, 0]])
DEFAULT_THETA_TO_S = np.array([[1], [0], [1], [0], [1], [0]])
DEFAULT_S_TO_R = np.array([[1, 0, 0, 1, 0, 0]])
DEFAULT_A_TO_R = np.array([[1, 0]])

ACTION_COST = 0.1
THETA_S_FREQ = 0.5
THETA_R_FREQ = 0.3


def _random_graph(d: int, m: int, p: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A sparse graph for sizes other than the default: self-edges but on the last dim, about
    d/2 cross edges, one action parent on most dims, θ on about half the dims."""
    s_to_s = np.eye(d, dtype=int)
    if d >= 3:
        s_to_s[d - 1, d - 1] = 0
    for _ in range(max(1, d // 2) if d > 1 else 0):
        child, parent = rng.choice(d, size=2, replace=False)
        s_to_s[child, parent] = 1
    a_to_s = np.zeros((d, m), dtype=int)
    for k in range(d):
        if k < m or rng.random() < 0.7:
            a_to_s[k, k % m if k < m else rng.integers(m)] = 1
    theta_to_s = np.zeros((d, p), dtype=int)
    for j in range(p):
        theta_to_s[rng.choice(d, size=max(1, d // 2), replace=False), j] = 1
    s_to_r = np.zeros((1, d), dtype=int)
    s_to_r[0, rng.choice(d, size=max(1, d // 3), replace=False)] = 1
    a_to_r = np.zeros((1, m), dtype=int)
    a_to_r[0, 0] = 1
    return {"s->s": s_to_s, "a->s": a_to_s, "theta_s->s": theta_to_s, "s->r": s_to_r,
            "a->r": a_to_r}


def _signed(
    rng: np.random.Generator, low: float, high: float, shape: tuple[int, ...]
) -> np.ndarray:
    """Weights with magnitude in [low, high] and a random sign (never near zero: faithfulness)."""
    return rng.uniform(low, high, shape) * rng.choice([-1.0, 1.0], shape)


class SyntheticFNMDP(NonStationaryEnv):
    """Factored non-stationary MDP with the known graph `true_graph()` (see the module docstring).

    Options: state_dim d, action_dim m, theta_s_dim p, episode_length, noise_std σ_s,
    reward_noise_std σ_r, structure_seed (graph for non-default sizes, and all weights).
    """

    def __init__(
        self,
        pixels: bool = False,
        image_size: int = 64,
        frame_stack: int = 4,
        camera: str | None = None,
        fast_render: bool = True,
        *,
        state_dim: int = 6,
        action_dim: int = 2,
        theta_s_dim: int = 1,
        episode_length: int = 50,
        noise_std: float = 0.05,
        reward_noise_std: float = 0.05,
        structure_seed: int = 0,
    ) -> None:
        del fast_render  # nothing to speed up: the picture is drawn with numpy
        if camera is not None:
            raise ValueError(f"synthetic_fnmdp has no cameras; got camera={camera!r}")
        if min(state_dim, action_dim, theta_s_dim) < 1:
            raise ValueError(
                f"sizes must be >= 1, got d={state_dim}, m={action_dim}, p={theta_s_dim}"
            )
        if noise_std < 0 or reward_noise_std < 0:
            raise ValueError(f"noise must be >= 0, got {noise_std}, {reward_noise_std}")
        d, m, p = state_dim, action_dim, theta_s_dim
        rng = np.random.default_rng(structure_seed)
        graph = self._draw_graph(d, m, p, rng)
        self._graph = {key: value.astype(np.int64) for key, value in graph.items()}
        self._graph["theta_s->theta_s"] = np.eye(p, dtype=np.int64)
        self._graph["theta_r->theta_r"] = np.eye(1, dtype=np.int64)
        # Weights (masked once here, so the transition cannot read a non-parent).
        cross = _signed(rng, 0.5, 1.2, (d, d))
        np.fill_diagonal(cross, rng.uniform(0.6, 0.95, d))
        self._w_s = cross * self._graph["s->s"]
        self._w_a = _signed(rng, 0.5, 1.0, (d, m)) * self._graph["a->s"]
        self._w_theta = _signed(rng, 0.5, 1.0, (d, p)) * self._graph["theta_s->s"]
        self._bias = rng.uniform(-0.2, 0.2, d)
        self._kappa = _signed(rng, 0.3, 0.8, (d,)) * self._graph["s->r"][0]
        self.noise_std = float(noise_std)
        self.reward_noise_std = float(reward_noise_std)

        self._draw_mechanisms(rng)
        self.state_names = tuple(f"s{k}" for k in range(d))
        theta_s_names = tuple(f"theta_s{j}" for j in range(p))
        super().__init__(
            schedules=self._schedules(theta_s_names),
            theta_s_names=theta_s_names,
            theta_r_names=("theta_r",),
            episode_length=episode_length,
            action_space=gym.spaces.Box(-1.0, 1.0, (m,), np.float32),
            pixels=pixels,
            image_size=image_size,
            frame_stack=frame_stack,
        )
        self._s = np.zeros(d)
        self._colours = (64 + 191 * np.random.default_rng(1).random((d, 3))).astype(np.uint8)

    # --- what a process is made of (hooks for `generated.GeneratedFNMDP`) ---------------------

    def _draw_graph(self, d: int, m: int, p: int,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
        """The masks over states, actions and reward: the default graph, else a random one."""
        if (d, m, p) == (6, 2, 1):
            return {"s->s": DEFAULT_S_TO_S, "a->s": DEFAULT_A_TO_S,
                    "theta_s->s": DEFAULT_THETA_TO_S, "s->r": DEFAULT_S_TO_R,
                    "a->r": DEFAULT_A_TO_R}
        return _random_graph(d, m, p, rng)

    def _draw_mechanisms(self, rng: np.random.Generator) -> None:
        """Extra mechanism parameters drawn after the weights (none here)."""

    def _schedules(self, theta_s_names: tuple[str, ...]) -> tuple[FactorSchedule, ...]:
        """θ^s_{j,i} = sin(0.5 i + j) and θ^r_i = cos(0.3 i), across episodes."""
        return (
            FactorSchedule(
                theta_s_names, ACROSS_EPISODE,
                lambda i, t, _rng: {n: math.sin(THETA_S_FREQ * i + j)
                                    for j, n in enumerate(theta_s_names)},
                "θ^s_{j,i} = sin(0.5 i + j)",
            ),
            FactorSchedule(("theta_r",), ACROSS_EPISODE,
                           lambda i, t, _rng: {"theta_r": math.cos(THETA_R_FREQ * i)},
                           "θ^r_i = cos(0.3 i)"),
        )

    def _pre_activation(
        self, state: np.ndarray, action: np.ndarray, theta_s: np.ndarray
    ) -> np.ndarray:
        """The argument of the transition's tanh: additive in the masked parents."""
        return state @ self._w_s.T + action @ self._w_a.T + theta_s @ self._w_theta.T + self._bias

    # --- the true model -------------------------------------------------------------------------

    def true_graph(self) -> dict[str, np.ndarray]:
        """The true masks as 0/1 int arrays, rows children, columns parents (copies)."""
        return {key: value.copy() for key, value in self._graph.items()}

    def true_s_min(self) -> tuple[int, ...]:
        """Indices of the state dims with a directed path to the reward, ascending."""
        return tuple(reward_ancestors(self._graph["s->s"], self._graph["s->r"]))

    def transition_mean(
        self, state: np.ndarray, action: np.ndarray, theta_s: np.ndarray
    ) -> np.ndarray:
        """E[s' | s, a, θ^s]: `(..., d)`, `(..., m)`, `(..., p)` -> `(..., d)` (noise-free f)."""
        return np.tanh(self._pre_activation(state, action, theta_s))

    def reward_mean(self, state: np.ndarray, action: np.ndarray, theta_r: np.ndarray) -> np.ndarray:
        """E[r | s, a, θ^r]: `(..., d)`, `(..., m)`, `(..., 1)` -> `(...)` (noise-free h)."""
        c_s, c_a = self._graph["s->r"][0], self._graph["a->r"][0]
        error = (state - self._kappa * theta_r) ** 2
        return -(error * c_s).sum(-1) - ACTION_COST * (action**2 * c_a).sum(-1)

    def set_state(self, state: np.ndarray) -> None:
        """Put the process in `state` `(d,)` (for probing the transition, as the tests do)."""
        self._s = np.asarray(state, dtype=np.float64).reshape(self._s.shape).copy()

    # --- NonStationaryEnv hooks -------------------------------------------------------------------

    def _theta_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        theta_s = np.array([self.theta[name] for name in self.theta_s_names])
        return theta_s, np.array([self.theta["theta_r"]])

    def _reset_sim(self, rng: np.random.Generator) -> None:
        self._s = rng.uniform(-0.5, 0.5, self._s.shape)

    def _apply_theta(self, theta: Mapping[str, float]) -> None:
        """Nothing to push into a simulator: the transition reads `self.theta` at each step."""

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        rng = self.np_random  # the generator `reset` seeded (restored by `load_state_dict`)
        a = np.asarray(action, dtype=np.float64)
        theta_s, theta_r = self._theta_arrays()
        reward = float(self.reward_mean(self._s, a, theta_r))
        reward += self.reward_noise_std * float(rng.standard_normal())
        mean = self.transition_mean(self._s, a, theta_s)
        self._s = mean + self.noise_std * rng.standard_normal(self._s.shape)
        return reward, {}

    def _state(self) -> np.ndarray:
        return self._s.astype(np.float32)

    def _render_frame(self, image_size: int) -> np.ndarray:
        """d bars on a dark background, heights ∝ state clipped to [−1.2, 1.2], zero at mid-height.

        `(image_size, image_size, 3)` uint8; at sizes below d some bars are 0 px wide.
        """
        size = image_size
        frame = np.full((size, size, 3), 24, dtype=np.uint8)
        frame[size // 2, :] = 96
        edges = np.linspace(0, size, len(self._s) + 1).round().astype(int)
        rows = np.arange(size)[:, None]
        for k, value in enumerate(np.clip(self._s, -1.2, 1.2)):
            top = size / 2 - value / 1.2 * (size / 2)
            low, high = sorted((top, size / 2))
            column = ((rows >= math.floor(low)) & (rows <= math.ceil(high) - 1))[:, 0]
            left, right = edges[k], edges[k + 1]
            right -= int(right - left >= 3)  # a 1 px gap between bars wide enough to keep one
            frame[column, left:right] = self._colours[k]
        return frame
