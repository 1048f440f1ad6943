"""Render the README's example frames with the project's own renderer (128×128 PNGs)."""

from pathlib import Path

import cv2
import numpy as np

from pixel_fans.envs import make_env

OUT = Path(__file__).resolve().parents[1] / "docs" / "images"


def save(task: str, name: str, steps: int) -> None:
    env, _ = make_env(task, pixels=True, image_size=128, frame_stack=1, seed=0)
    obs, _ = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
    cv2.imwrite(str(OUT / name), cv2.cvtColor(obs[-1], cv2.COLOR_RGB2BGR))
    env.close()


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    save("sawyer_peg", "sawyer_peg_128.png", steps=10)
    save("half_cheetah_wind_aep", "half_cheetah_128.png", steps=10)
    save("minitaur_mass_cont", "minitaur_128.png", steps=10)
