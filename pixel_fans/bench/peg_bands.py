"""`python -m pixel_fans.bench.peg_bands`: how far Sawyer-Peg's goals lie, and whether random
actions ever find them.

For `--episodes` episodes of `sawyer_peg` (symbolic) with uniform random actions in [-1, 1], it
groups episodes by the goal's band (sideways near / far from the peg, forward low / high; C.2's
four bands as mapped in `envs/sawyer.py`) and prints per band the peg head's start-to-goal
distance, the random policy's success rate and the mean of each episode's smallest
`peg_to_goal`. A task whose goals a random policy never reaches gives SAC, whose reward is the
success indicator, nothing to learn from until its own exploration scores.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from pixel_fans.envs import make_env
from pixel_fans.envs import sawyer as sw

BANDS = {(0, 0): "far sideways, forward low", (0, 1): "far sideways, forward high",
         (1, 0): "near sideways, forward low", (1, 1): "near sideways, forward high"}
"""(sideways index, forward index) → name; near sideways: the box nearer the peg (larger x)."""


def band_of(box: np.ndarray) -> tuple[int, int]:
    """(sideways, forward) band indices of a box position."""
    sideways = int(box[0] - sw.PEG_BOX_CENTRE_X > 0)
    forward = int(box[1] > float(np.mean(sw.PEG_FORWARD_BANDS)))
    return sideways, forward


def measure(episodes: int, seed: int) -> dict[tuple[int, int], dict[str, float]]:
    """Per band: episodes, mean start-to-goal distance, success rate, mean smallest distance."""
    env, _ = make_env("sawyer_peg", seed=seed)
    peg = env.unwrapped
    assert isinstance(peg, sw.SawyerPegTask)
    rng = np.random.default_rng(seed)
    rows: dict[tuple[int, int], list[tuple[float, bool, float]]] = defaultdict(list)
    try:
        for _ in range(episodes):
            _, info = env.reset()
            start = float(np.linalg.norm(peg._mw._get_site_pos("pegHead") - info["goal"]))
            success, least, done = False, start, False
            while not done:
                action = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
                _, _, terminated, truncated, info = env.step(action)
                success |= bool(info["success"])
                least = min(least, float(info["peg_to_goal"]))
                done = terminated or truncated
            rows[band_of(info["box"])].append((start, success, least))
    finally:
        env.close()
    return {band: {"episodes": float(len(values)),
                   "start_to_goal": float(np.mean([v[0] for v in values])),
                   "success": float(np.mean([v[1] for v in values])),
                   "min_to_goal": float(np.mean([v[2] for v in values]))}
            for band, values in sorted(rows.items())}


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.peg_bands",
                                     description=__doc__)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    lines = [f"sawyer_peg, {args.episodes} random-action episodes (seed {args.seed})",
             f"{'band':<28} {'episodes':>8} {'start-to-goal m':>16} {'success':>8} "
             f"{'min to goal m':>14}"]
    for band, row in measure(args.episodes, args.seed).items():
        lines.append(f"{BANDS[band]:<28} {row['episodes']:8.0f} {row['start_to_goal']:16.3f} "
                     f"{row['success']:8.3f} {row['min_to_goal']:14.3f}")
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
