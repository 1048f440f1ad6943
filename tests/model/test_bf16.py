"""FN-VAE updates under bf16 autocast (`ModelUpdater.bf16`, `--run.model-bf16`): the losses are
those of fp32 to bf16's precision, and the weights, gradients and Adam stay fp32."""

import pytest
import torch
from fnvae_helpers import make_batch, make_model

from pixel_fans.model.training import ModelUpdater


@pytest.mark.parametrize("pixels", [False, True])
def test_bf16_losses_match_fp32_to_its_precision_and_the_weights_stay_fp32(pixels: bool) -> None:
    batch = make_batch(pixels)
    losses = {}
    for bf16 in (False, True):
        model = make_model(pixels)
        updater = ModelUpdater(model, bf16=bf16)
        torch.manual_seed(1)  # the same reparameterisation noise
        losses[bf16] = updater.update(batch)
        assert all(p.dtype == torch.float32 for p in model.parameters())
        assert all(state["exp_avg"].dtype == torch.float32
                   for state in updater.optimizer.state.values())
    fp32, bf16_losses = losses[False], losses[True]
    assert set(fp32) == set(bf16_losses) and "loss/total" in fp32
    assert bf16_losses["loss/total"] == pytest.approx(fp32["loss/total"], rel=0.05)
    assert bf16_losses != fp32  # it did compute in bf16
