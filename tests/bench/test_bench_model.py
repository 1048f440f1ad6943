"""`pixel_fans.bench.model` on a tiny budget: real Sawyer-Peg frames (16 px), real tiny FN-VAE."""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from pixel_fans.bench.model import (
    best_correlations,
    collect,
    episode_batch,
    reconstruction_psnr,
    run,
)
from pixel_fans.model import FNVAE, FNVAEConfig


def test_tiny_benchmark_gives_finite_figures() -> None:
    args = argparse.Namespace(
        task="sawyer_peg", image_size=16, frame_stack=4, episodes=2, heldout=2, updates=3,
        batch=2, length=4, time_batch=2, time_iters=1, no_compile=True, compile_timeout=60.0,
        tiny=True, seed=0, bf16=True,
    )
    torch.set_num_threads(1)
    result = run(args)
    for key in ("psnr_before", "psnr_after"):
        value = result[key]
        assert isinstance(value, float) and math.isfinite(value) and value > 0, (key, value)
    for r, dim in [*result["corr_held"], *result["corr_train"]]:  # type: ignore[misc]
        assert (math.isnan(r) and dim == -1) or (-1.0 <= r <= 1.0 and dim >= 0)
    timings = result["timings"]
    assert set(timings) == {"eager fp32", "eager bf16 autocast"}  # type: ignore[arg-type]
    assert all(t > 0 for t in timings.values())  # type: ignore[attr-defined]
    losses = result["losses"]
    assert len(losses) == 3 and all(math.isfinite(x) for x in losses)  # type: ignore[arg-type]


def test_psnr_of_collected_frames_and_correlation_bounds() -> None:
    data, spec = collect("sawyer_peg", 1, 16, 2, seed=1)
    assert data.obs.shape == (1, spec.episode_length, 2, 16, 16, 3)
    assert data.obs.dtype == np.uint8 and data.goal.shape == (1, len(spec.theta_r_names))
    torch.manual_seed(0)
    model = FNVAE(spec, FNVAEConfig.tiny())
    batch = episode_batch(data, slice(0, 1))
    psnr = reconstruction_psnr(model, {k: v[:, :5] for k, v in batch.items()})
    assert math.isfinite(psnr) and psnr > 0
    gen = np.random.default_rng(0)
    truth = gen.normal(size=(12, 2))
    inferred = np.stack([-2.0 * truth[:, 1] + 1.0, gen.normal(size=12)], 1)
    (r0, _), (r1, d1) = best_correlations(inferred, truth)
    assert -1.0 <= r0 <= 1.0
    assert d1 == 0 and abs(r1 + 1.0) < 1e-6
