"""`python -m pixel_fans.bench.peg_bands`: how far Sawyer-Peg's goals lie, and whether random
actions ever find them.

For `--episodes` episodes of `sawyer_peg` (symbolic, `--layout` surround or table, the peg held
or, with `--no-hold-peg`, the gripper acted on too) with uniform random actions in [-1, 1], it
groups episodes by the goal's band (C.2's four bands as mapped in `envs/sawyer.py`: forward
low / high, and sideways below / above the peg head in the surround layout, far / near the peg
in the table one) and prints per band the peg head's start-to-goal distance, the random policy's
success rate and the mean of each episode's smallest `peg_to_goal`. A task whose goals a random
policy never reaches gives SAC nothing to learn from under the appendix's success-indicator
reward until its own exploration scores.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from pixel_fans.envs import make_env
from pixel_fans.envs import sawyer as sw

SIDEWAYS = {"surround": ("below", "above"), "table": ("far", "near")}
"""Sideways band names per layout, by index: the box below / above the peg head (surround), or
farther from / nearer to the peg (table, larger x)."""


def band_name(band: tuple[int, int], layout: str) -> str:
    sideways, forward = band
    return f"{SIDEWAYS[layout][sideways]} sideways, forward {('low', 'high')[forward]}"


def band_of(goal: np.ndarray, layout: str) -> tuple[int, int]:
    """(sideways, forward) band indices of a goal position."""
    if layout == "surround":
        sideways = int(goal[2] > sw.SURROUND_HEAD[2])
    else:
        sideways = int(sw.peg_box(goal, layout)[0] - sw.PEG_BOX_CENTRE_X > 0)
    forward = int(goal[1] > float(np.mean(sw.PEG_FORWARD_BANDS)))
    return sideways, forward


def measure(episodes: int, seed: int, layout: str = "surround", hold_peg: bool = True
            ) -> dict[tuple[int, int], dict[str, float]]:
    """Per band: episodes, mean start-to-goal distance, success rate, mean smallest distance."""
    env, spec = make_env("sawyer_peg", seed=seed, layout=layout, hold_peg=hold_peg)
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
                action = rng.uniform(-1.0, 1.0, spec.action_dim).astype(np.float32)
                _, _, terminated, truncated, info = env.step(action)
                success |= bool(info["success"])
                least = min(least, float(info["peg_to_goal"]))
                done = terminated or truncated
            rows[band_of(info["goal"], layout)].append((start, success, least))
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
    parser.add_argument("--layout", choices=sw.PEG_LAYOUTS, default="surround")
    parser.add_argument("--no-hold-peg", dest="hold_peg", action="store_false",
                        help="random gripper actions too (Meta-World's 4-D action), which drop "
                        "the peg")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    grip = "peg held" if args.hold_peg else "random gripper"
    lines = [f"sawyer_peg ({args.layout} layout, {grip}), {args.episodes} random-action "
             f"episodes (seed {args.seed})",
             f"{'band':<28} {'episodes':>8} {'start-to-goal m':>16} {'success':>8} "
             f"{'min to goal m':>14}"]
    for band, row in measure(args.episodes, args.seed, args.layout, args.hold_peg).items():
        lines.append(f"{band_name(band, args.layout):<28} {row['episodes']:8.0f} "
                     f"{row['start_to_goal']:16.3f} {row['success']:8.3f} "
                     f"{row['min_to_goal']:14.3f}")
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
