"""Small EnvSpecs and batches for the FN-VAE tests (real model, tiny sizes, 16-px frames)."""

from __future__ import annotations

import torch

from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, FNVAEConfig

STATE_DIM, ACTION_DIM, FRAMES, IMAGE = 4, 2, 2, 16


def make_spec(pixels: bool, change_kind: str = "across_episode") -> EnvSpec:
    """A spec with one true θ^s and two true θ^r names."""
    return EnvSpec(
        task="test",
        pixels=pixels,
        obs_shape=(FRAMES, IMAGE, IMAGE, 3) if pixels else (STATE_DIM,),
        state_dim=STATE_DIM,
        state_names=tuple(f"x{i}" for i in range(STATE_DIM)),
        action_dim=ACTION_DIM,
        action_low=-1.0,
        action_high=1.0,
        episode_length=3,
        theta_s_names=("wind",),
        theta_r_names=("goal_x", "goal_y"),
        change_kind=change_kind,
        change_interval=3,
        image_size=IMAGE if pixels else 0,
        frame_stack=FRAMES if pixels else 1,
    )


def make_model(pixels: bool, seed: int = 0, **overrides: object) -> FNVAE:
    torch.manual_seed(seed)
    return FNVAE(make_spec(pixels), FNVAEConfig.tiny(**overrides))


def make_batch(
    pixels: bool, batch: int = 2, steps: int = 6, episode: int = 3, seed: int = 0,
    continuous: bool = False,
) -> dict[str, torch.Tensor]:
    """Episodes of `episode` steps back to back; θ changes at episode starts (or every step)."""
    gen = torch.Generator().manual_seed(seed)
    shape = (batch, steps, FRAMES, IMAGE, IMAGE, 3) if pixels else (batch, steps, STATE_DIM)
    obs = (
        torch.randint(0, 256, shape, generator=gen, dtype=torch.uint8)
        if pixels
        else torch.randn(shape, generator=gen)
    )
    is_first = torch.zeros(batch, steps, dtype=torch.bool)
    is_first[:, ::episode] = True
    change_point = torch.ones_like(is_first) if continuous else is_first.clone()
    return {
        "obs": obs,
        "action": torch.rand(batch, steps, ACTION_DIM, generator=gen) * 2 - 1,
        "reward": torch.randn(batch, steps, generator=gen),
        "is_first": is_first,
        "change_point": change_point,
    }
