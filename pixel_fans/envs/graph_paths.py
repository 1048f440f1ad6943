"""Paths in a factored MDP's graph: the states with a directed path to the reward (s^min) and the
factors that reach them (θ^min), B.2-B.3.

Both the envs' true graphs and the FN-VAE's learned one are read this way, so it sits below
both. Masks are `(children, parents)` matrices.
"""

from __future__ import annotations

import numpy as np


def _closure(parents_of: np.ndarray, seeds: set[int]) -> list[int]:
    """`seeds` and every node reachable from them by following `parents_of[child]` edges."""
    reached, frontier = set(seeds), list(seeds)
    while frontier:
        child = frontier.pop()
        for parent in np.flatnonzero(parents_of[child]).tolist():
            if parent not in reached:
                reached.add(parent)
                frontier.append(parent)
    return sorted(reached)


def reward_ancestors(s_to_s: np.ndarray, s_to_r: np.ndarray) -> list[int]:
    """State indices with a directed path to r: s_to_s `(d, d)` [child, parent], s_to_r `(d,)`."""
    seeds = set(np.flatnonzero(np.asarray(s_to_r).reshape(-1) > 0).tolist())
    return _closure(np.asarray(s_to_s) > 0, seeds)


def theta_ancestors(
    theta_to_s: np.ndarray, theta_to_theta: np.ndarray, targets: list[int]
) -> list[int]:
    """θ indices reaching any state in `targets`: directly (theta_to_s `(d, p)`) or via θ→θ."""
    direct = np.asarray(theta_to_s)[targets] > 0 if targets else np.zeros((0, 0), bool)
    seeds = set(np.flatnonzero(direct.any(0)).tolist()) if direct.size else set()
    return _closure(np.asarray(theta_to_theta) > 0, seeds)
