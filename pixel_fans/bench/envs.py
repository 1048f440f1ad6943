"""`python -m pixel_fans.bench.envs`: env throughput, against bare MuJoCo and with 2 workers.

For each task: env steps/s symbolic and with pixels (stacked frames at --image-size; resets timed
apart, in ms, since the bare loop has none), and, for
MuJoCo tasks, the bare cost of the same work on the same scene — `frame_skip` calls of mj_step and
one `mujoco.Renderer.render` with the env's render settings — so `ratio` is the share of the
simulator's own speed that the env keeps. Last, steps/s of one task with 2 worker processes
(gymnasium's AsyncVectorEnv) against 1.

Software GL (llvmpipe) spawns render threads per context; `LP_NUM_THREADS=1` (set here unless the
user set it) keeps two worker processes from fighting over the two cores.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import cast

os.environ.setdefault("LP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np

from pixel_fans.envs import MissingSuite, env_factory, make_env, task_names
from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.rendering import MujocoCamera, MujocoScene


def env_rate(task: str, pixels: bool, image_size: int, steps: int) -> tuple[float, float]:
    """`(env steps/s, ms per reset)` with uniformly random actions.

    Only `step()` calls count toward the rate: that is the work the bare-MuJoCo loop repeats.
    Resets (Sawyer-Peg's includes its 34-step grasp pre-roll) are timed on their own.
    """
    env, _ = make_env(task, pixels=pixels, image_size=image_size, seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    space = cast(gym.spaces.Box, env.action_space)
    low, high = space.low, space.high
    stepping = resetting = 0.0
    resets = 0
    for _ in range(steps):
        action = rng.uniform(low, high)
        start = time.perf_counter()
        *_, terminated, truncated, _ = env.step(action)
        stepping += time.perf_counter() - start
        if terminated or truncated:
            start = time.perf_counter()
            env.reset()
            resetting += time.perf_counter() - start
            resets += 1
    env.close()
    return steps / stepping, 1000 * resetting / max(resets, 1)


def bare_rate(scene: MujocoScene, image_size: int, steps: int) -> float:
    """mj_step × frame_skip + one render with the same settings, per second, on the same model."""
    import mujoco

    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    camera = MujocoCamera(scene.model, image_size, scene.camera)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(scene.model, data, nstep=scene.frame_skip)
        camera.render(data)
    rate = steps / (time.perf_counter() - start)
    camera.close()
    return rate


def vector_rate(task: str, workers: int, image_size: int, steps: int) -> float:
    """Total env steps/s of `workers` pixel envs, each in its own process."""
    factories = [env_factory(task, pixels=True, image_size=image_size, seed=i)
                 for i in range(workers)]
    vector = gym.vector.AsyncVectorEnv(factories, context="spawn")
    vector.reset(seed=0)
    vector.action_space.seed(0)
    start = time.perf_counter()
    for _ in range(steps // workers):
        vector.step(vector.action_space.sample())
    rate = (steps // workers) * workers / (time.perf_counter() - start)
    vector.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.envs", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="*", default=None, help="tasks to time (default: all)")
    parser.add_argument("--image-size", type=int, default=64, help="frame size for pixel runs")
    parser.add_argument("--steps", type=int, default=300, help="env steps timed per measurement")
    parser.add_argument("--vector-task", default="sawyer_peg", help="task of the 2-worker run")
    args = parser.parse_args()

    print(f"image size {args.image_size}, {args.steps} steps each, "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}, LP_NUM_THREADS={os.environ['LP_NUM_THREADS']}")
    header = (f"{'task':32} {'symbolic/s':>11} {'pixels/s':>9} {'bare MuJoCo/s':>14} "
              f"{'ratio':>6} {'reset ms':>9}")
    print(header)
    print("-" * len(header))
    for task in args.tasks or task_names():
        try:
            symbolic, _ = env_rate(task, False, args.image_size, args.steps)
            pixels, reset_ms = env_rate(task, True, args.image_size, args.steps)
        except MissingSuite as error:
            print(f"{task:32} skipped: {error}")
            continue
        env, _ = make_env(task, pixels=True, image_size=args.image_size)
        scene = cast(NonStationaryEnv, env.unwrapped).mujoco_scene()
        bare = bare_rate(scene, args.image_size, args.steps) if scene is not None else None
        env.close()
        bare_text = f"{bare:14.0f} {pixels / bare:6.2f}" if bare else f"{'-':>14} {'-':>6}"
        print(f"{task:32} {symbolic:11.0f} {pixels:9.0f} {bare_text} {reset_ms:9.1f}")

    one = vector_rate(args.vector_task, 1, args.image_size, args.steps)
    two = vector_rate(args.vector_task, 2, args.image_size, 2 * args.steps)
    print(f"\n{args.vector_task} pixels, AsyncVectorEnv: 1 worker {one:.0f} steps/s, "
          f"2 workers {two:.0f} steps/s ({two / one:.2f}x)")


if __name__ == "__main__":
    main()
