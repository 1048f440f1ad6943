"""Random factored non-stationary MDPs: processes no recipe was tuned on, for `bench.structure`.

`GeneratedFNMDP` draws a whole process from `process_seed`: a sparse graph over states, actions
and the reward, nonlinear mechanisms, θ^s on some states, θ^r on the reward, distractor states
and one of three change schedules. Its dynamics and reward have the form of `synthetic_fnmdp`
(`envs/synthetic.py`), with one more nonlinearity: a child with two or more parents also gets
the product of two of them inside its tanh,

    s'_k = tanh( W^s_k · (C^{s→s}_k ⊙ s) + W^a_k · (C^{a→s}_k ⊙ a) + W^θ_k · (C^{θs→s}_k ⊙ θ^s)
                 + b_k + u_k x_{k,1} x_{k,2} ) + σ_s ε,

    r = −Σ_j c^{s→r}_j (s_j − κ_j θ^r)² − λ Σ_k c^{a→r}_k a_k² + σ_r ε.

Sizes (`size`): `small` d = 5 (one a distractor), m = 2, one θ^s; `large` d = 10 (two
distractors), m = 3, two θ^s. Distractors evolve on their own and may follow core states, but no
core state and not the reward reads them, so they are never in s^min. Every core state is
controllable: an action reaches it along the graph (so under a random policy it varies).

Schedules (`change`; i the episode, t the global step):
`across_episode` θ^s_j = sin(0.5 i + j), θ^r = cos(0.3 i);
`within_episode` θ^s_j = sin(0.4 ⌊t/10⌋ + j), θ^r = cos(0.3 ⌊t/10⌋), every 10 steps;
`continuous` θ^s_j = sin(0.01 t + j), θ^r = cos(0.006 t).
"""

from __future__ import annotations

import math

import numpy as np

from pixel_fans.envs.schedules import (
    ACROSS_EPISODE,
    CONTINUOUS,
    WITHIN_EPISODE,
    FactorSchedule,
)
from pixel_fans.envs.synthetic import SyntheticFNMDP, _signed

SIZES = {"small": (5, 2, 1, 1), "large": (10, 3, 2, 2)}
"""size → (state dims d, action dims m, θ^s dims p, distractor states)."""
CHANGES = (ACROSS_EPISODE, WITHIN_EPISODE, CONTINUOUS)
WITHIN_INTERVAL = 10


def generated_graph(d: int, m: int, p: int, distractors: int,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A sparse random graph, rows children: self-edges on most states, about one cross edge per
    two core states, an action parent on most states (each action drives one at least), each θ^s
    on one to half of the core states, and the reward on about a third of them and on a0.
    Every core state is controllable (`uncontrollable_states`): one that no action reaches is
    given an action parent."""
    core = d - distractors
    s_to_s = np.zeros((d, d), dtype=int)
    for k in range(d):
        s_to_s[k, k] = int(rng.random() < 0.8)
    for _ in range(max(1, core // 2)):
        child, parent = rng.choice(core, size=2, replace=False)
        s_to_s[child, parent] = 1
    for k in range(core, d):  # a distractor may follow a core state, never the other way
        if rng.random() < 0.5:
            s_to_s[k, rng.integers(core)] = 1
    a_to_s = np.zeros((d, m), dtype=int)
    for k in range(d):
        if rng.random() < 0.7:
            a_to_s[k, rng.integers(m)] = 1
    for j in range(m):
        if not a_to_s[:, j].any():
            a_to_s[rng.integers(d), j] = 1
    theta_to_s = np.zeros((d, p), dtype=int)
    for j in range(p):
        count = int(rng.integers(1, max(1, core // 2) + 1))
        theta_to_s[rng.choice(core, size=count, replace=False), j] = 1
    s_to_r = np.zeros((1, d), dtype=int)
    s_to_r[0, rng.choice(core, size=max(1, round(core / 3)), replace=False)] = 1
    a_to_r = np.zeros((1, m), dtype=int)
    a_to_r[0, 0] = 1
    # Last, so that a process which needs no fix draws exactly what it drew before the rule.
    while (uncontrolled := uncontrollable_states(s_to_s, a_to_s, core)).size:
        a_to_s[uncontrolled[0], rng.integers(m)] = 1
    return {"s->s": s_to_s, "a->s": a_to_s, "theta_s->s": theta_to_s, "s->r": s_to_r,
            "a->r": a_to_r}


def uncontrollable_states(s_to_s: np.ndarray, a_to_s: np.ndarray, core: int) -> np.ndarray:
    """The core states (rows of the child-major masks `s_to_s` `(d, d)`, `a_to_s` `(d, m)`) that
    no directed path from an action reaches, in increasing order.

    Such a state is noise around a constant, or a function of θ^s alone, under any policy: as a
    reward parent its effect was below the reward noise (a parentless state of std σ_s = 0.05
    carried 0.2% of `large` 1's reward variance before the rule), so neither the FN-VAE nor the
    CI test could find the edge, and a benchmark of structure learning should not ask it to.
    """
    reached = np.asarray(a_to_s, dtype=bool).sum(axis=1) > 0
    while True:  # a child of a reached state is reached
        grown = reached | (np.asarray(s_to_s, dtype=bool)[:, reached].sum(axis=1) > 0)
        if np.array_equal(grown, reached):
            return np.flatnonzero(~reached[:core])
        reached = grown


class GeneratedFNMDP(SyntheticFNMDP):
    """A random factored non-stationary MDP drawn from `process_seed` (see the module docstring).

    Options: size (`small` | `large`), change (`across_episode` | `within_episode` |
    `continuous`), process_seed, episode_length, noise_std σ_s, reward_noise_std σ_r.
    """

    def __init__(
        self,
        pixels: bool = False,
        image_size: int = 64,
        frame_stack: int = 4,
        camera: str | None = None,
        fast_render: bool = True,
        *,
        size: str = "small",
        change: str = "across_episode",  # a literal: `python -m pixel_fans.envs` shows it
        process_seed: int = 0,
        episode_length: int = 50,
        noise_std: float = 0.05,
        reward_noise_std: float = 0.05,
    ) -> None:
        if size not in SIZES:
            raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
        if change not in CHANGES:
            raise ValueError(f"change must be one of {CHANGES}, got {change!r}")
        d, m, p, self.distractors = SIZES[size]
        self.change = change
        super().__init__(pixels, image_size, frame_stack, camera, fast_render, state_dim=d,
                         action_dim=m, theta_s_dim=p, episode_length=episode_length,
                         noise_std=noise_std, reward_noise_std=reward_noise_std,
                         structure_seed=process_seed)

    def _draw_graph(self, d: int, m: int, p: int,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
        return generated_graph(d, m, p, self.distractors, rng)

    def _draw_mechanisms(self, rng: np.random.Generator) -> None:
        """The pairwise term: each child with two or more parents gets two of them, a weight."""
        d = self._w_a.shape[0]
        parents = np.concatenate([self._graph["s->s"], self._graph["a->s"]], axis=1)
        self._pairs = np.zeros((d, 2), dtype=int)
        self._pair_weight = np.zeros(d)
        for k in range(d):
            candidates = np.flatnonzero(parents[k])
            if candidates.size >= 2:
                self._pairs[k] = rng.choice(candidates, size=2, replace=False)
                self._pair_weight[k] = _signed(rng, 0.5, 1.0, ())

    def _schedules(self, theta_s_names: tuple[str, ...]) -> tuple[FactorSchedule, ...]:
        def phase(i: int, t: int) -> tuple[float, float]:
            """(the θ^s argument, the θ^r argument) at episode i, global step t."""
            if self.change == ACROSS_EPISODE:
                return 0.5 * i, 0.3 * i
            if self.change == WITHIN_EPISODE:
                block = t // WITHIN_INTERVAL
                return 0.4 * block, 0.3 * block
            return 0.01 * t, 0.006 * t

        interval = WITHIN_INTERVAL if self.change == WITHIN_EPISODE else 1
        text = {ACROSS_EPISODE: ("sin(0.5 i + j)", "cos(0.3 i)"),
                WITHIN_EPISODE: ("sin(0.4 ⌊t/10⌋ + j)", "cos(0.3 ⌊t/10⌋)"),
                CONTINUOUS: ("sin(0.01 t + j)", "cos(0.006 t)")}[self.change]
        return (
            FactorSchedule(theta_s_names, self.change,
                           lambda i, t, _rng: {n: math.sin(phase(i, t)[0] + j)
                                               for j, n in enumerate(theta_s_names)},
                           f"θ^s_j = {text[0]}", interval),
            FactorSchedule(("theta_r",), self.change,
                           lambda i, t, _rng: {"theta_r": math.cos(phase(i, t)[1])},
                           f"θ^r = {text[1]}", interval),
        )

    def _pre_activation(
        self, state: np.ndarray, action: np.ndarray, theta_s: np.ndarray
    ) -> np.ndarray:
        inputs = np.concatenate([state, action], axis=-1)
        product = inputs[..., self._pairs[:, 0]] * inputs[..., self._pairs[:, 1]]
        return super()._pre_activation(state, action, theta_s) + self._pair_weight * product
