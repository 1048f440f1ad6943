"""`python -m pixel_fans.bench.replay_memory`: memory and sample time of a full pixel replay.

Fills a `ReplayBuffer` with `--capacity` slots of `--image-size` px frames (stacks of
`--frame-stack`, action dim `--action-dim`, episodes of `--episode-length` steps, each of which
takes one more slot for its final observation) and prints what it measured: the arrays' bytes,
the process's resident memory growth (read from /proc, so Linux only), the time per `add`, and
the median time to sample a batch of transitions and a batch of sequences. Frames are drawn from
a pool of random images: memory and copy costs do not depend on what the pixels show.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from pixel_fans.agent.replay import DEFAULT_CAPACITY, ReplayBuffer

MIB = 1 << 20


def rss_bytes() -> int:
    """Resident set size of this process, from /proc/self/status."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS line in /proc/self/status")


def fill(buffer: ReplayBuffer, episode_length: int, image_size: int,
         rng: np.random.Generator) -> tuple[int, int, float]:
    """Write `buffer.capacity` slots; return (steps, episodes, seconds per slot)."""
    pool = rng.integers(0, 256, (256, image_size, image_size, 3), dtype=np.uint8)
    theta = np.zeros(buffer.theta_dim, np.float32)
    theta_s = np.zeros(buffer.theta_s_dim or 0, np.float32)
    theta_r = np.zeros(buffer.theta_r_dim or 0, np.float32)
    actions = rng.uniform(-1, 1, (episode_length, buffer.action_dim)).astype(np.float32)
    steps = episodes = t = 0
    start = time.perf_counter()
    while buffer.written < buffer.capacity:
        frame = pool[buffer.written % len(pool)]
        if t == episode_length:
            buffer.add_final(frame, theta_true=theta, theta_s=theta_s, theta_r=theta_r)
            episodes, t = episodes + 1, 0
            continue
        buffer.add(frame, actions[t], -1.0, is_first=t == 0, terminated=False,
                   truncated=t == episode_length - 1, theta_true=theta, change_point=t == 0,
                   theta_s=theta_s, theta_r=theta_r)
        steps, t = steps + 1, t + 1
    return steps, episodes, (time.perf_counter() - start) / buffer.written


def median_seconds(call: Callable[[], object], repeats: int) -> float:
    call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--capacity", type=int, default=DEFAULT_CAPACITY, help="slots to fill")
    parser.add_argument("--image-size", type=int, default=64, help="square frame size in px")
    parser.add_argument("--frame-stack", type=int, default=4, help="frames per observation")
    parser.add_argument("--action-dim", type=int, default=4, help="action dimension")
    parser.add_argument("--theta-dim", type=int, default=2, help="true change factors stored")
    parser.add_argument("--inferred-dim", type=int, default=8,
                        help="width of the inferred θ^s and of θ^r stored (each)")
    parser.add_argument("--episode-length", type=int, default=40, help="steps per episode")
    parser.add_argument("--batch-size", type=int, default=256, help="transitions per sample")
    parser.add_argument("--sequences", type=int, default=32, help="sequences per sample")
    parser.add_argument("--length", type=int, default=10, help="steps per sequence")
    parser.add_argument("--repeats", type=int, default=20, help="timed samples (median shown)")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(0)
    before = rss_bytes()
    shape = (args.frame_stack, args.image_size, args.image_size, 3)
    buffer = ReplayBuffer(shape, args.action_dim, args.theta_dim, capacity=args.capacity,
                          theta_s_dim=args.inferred_dim, theta_r_dim=args.inferred_dim)
    steps, episodes, per_add = fill(buffer, args.episode_length, args.image_size, rng)
    grown = rss_bytes() - before
    frame = args.image_size * args.image_size * 3
    naive = steps * 2 * args.frame_stack * frame  # obs + next_obs stacks kept per transition

    transitions = median_seconds(lambda: buffer.sample_transitions(args.batch_size, rng),
                                 args.repeats)
    sequences = median_seconds(
        lambda: buffer.sample_sequences(args.sequences, args.length, rng), args.repeats)
    print(f"replay: {buffer.capacity:,} slots = {steps:,} steps + {episodes:,} final "
          f"observations, frames {shape[1:]} uint8, stack {args.frame_stack}, "
          f"action dim {args.action_dim}")
    print(f"  nbytes             {buffer.nbytes / MIB:8.1f} MiB  "
          f"({buffer.nbytes / buffer.capacity:,.0f} B per slot, a frame is {frame:,} B)")
    print(f"  process RSS growth {grown / MIB:8.1f} MiB")
    print(f"  stacked obs + next_obs per step would take {naive / MIB:,.1f} MiB "
          f"({naive / buffer.nbytes:.1f}x)")
    print(f"  add                {per_add * 1e6:8.1f} µs per slot")
    print(f"  sample {args.batch_size} transitions     {transitions * 1e3:7.2f} ms (median of "
          f"{args.repeats})")
    print(f"  sample {args.sequences} x {args.length} sequences   {sequences * 1e3:7.2f} ms "
          f"(median of {args.repeats})")


if __name__ == "__main__":
    main()
