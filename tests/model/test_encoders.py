"""The CNN encoder / transposed decoder over stacked frames, and the identity encoder."""

from __future__ import annotations

import pytest
import torch

from pixel_fans.encoders import (
    MIN_IMAGE_SIZE,
    ConvDecoder,
    ConvEncoder,
    IdentityEncoder,
    channels_to_frames,
    conv_geometry,
    frames_to_float,
    frames_to_uint8,
)

SIZES = (16, 32, 64, 84, 128)


@pytest.mark.parametrize("size", SIZES)
def test_encoder_decoder_sizes_follow_the_image(size: int) -> None:
    torch.manual_seed(0)
    k = 2
    encoder, decoder = ConvEncoder(k, size), ConvDecoder(7, k, size)
    geometry = conv_geometry(size)
    frames = torch.randint(0, 256, (1, 1, k, size, size, 3), dtype=torch.uint8)
    with torch.no_grad():
        features = encoder(frames)
        recon = decoder(torch.zeros(1, 1, 7))
    assert features.shape == (1, 1, 256 * geometry.out_size**2)
    assert encoder.feature_dim == features.shape[-1]
    assert recon.shape == (1, 1, k, size, size, 3)
    # the five layers really are the appendix's: 32, 64, 128, 256, 256 filters, kernels 5,3,3,3,4
    convs = [m for m in encoder.net if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 64, 128, 256, 256]
    assert [c.kernel_size[0] for c in convs] == [5, 3, 3, 3, 4]
    deconvs = [m for m in decoder.net if isinstance(m, torch.nn.ConvTranspose2d)]
    assert [c.kernel_size[0] for c in deconvs] == [4, 3, 3, 3, 5]


@pytest.mark.parametrize("size", (16, 32))
def test_a_one_by_one_map_is_computed_as_the_convolutions_would(size: int) -> None:
    """Up to 64 px the last encoder layer and the first decoder layer run as matmuls: the same
    values, and the same gradients on the same weights, as the convolutions."""
    torch.manual_seed(0)
    k = 2
    encoder, decoder = ConvEncoder(k, size), ConvDecoder(7, k, size)
    frames = torch.randint(0, 256, (3, 2, k, size, size, 3), dtype=torch.uint8)
    latent = torch.randn(3, 2, 7)

    def through_the_layers() -> tuple[torch.Tensor, torch.Tensor]:
        x = frames_to_float(frames).reshape(-1, 3 * k, size, size)
        features = encoder.net(x).reshape(3, 2, -1)
        maps = decoder.project(latent.reshape(-1, 7)).reshape(-1, decoder.in_channels, 1, 1)
        return features, channels_to_frames(decoder.net(maps).reshape(3, 2, 3 * k, size, size), k)

    grads = []
    for outputs in ((encoder(frames), decoder(latent)), through_the_layers()):
        encoder.zero_grad(), decoder.zero_grad()
        (outputs[0].square().sum() + outputs[1].square().sum()).backward()
        grads.append([p.grad.clone() for p in (*encoder.parameters(), *decoder.parameters())])
        torch.testing.assert_close(outputs[0], through_the_layers()[0], rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(outputs[1], through_the_layers()[1], rtol=1e-5, atol=1e-6)
    for fast, slow in zip(*grads, strict=True):
        torch.testing.assert_close(fast, slow, rtol=1e-4, atol=1e-5)


def test_geometry_halves_then_ends_with_a_valid_4x4() -> None:
    assert conv_geometry(64).sizes == (32, 16, 8, 4, 1)
    assert conv_geometry(84).sizes == (42, 21, 11, 6, 3)
    assert conv_geometry(16).sizes == (8, 4, 4, 4, 1)


def test_too_small_image_is_refused_with_the_minimum() -> None:
    with pytest.raises(ValueError, match=str(MIN_IMAGE_SIZE)):
        ConvEncoder(4, MIN_IMAGE_SIZE - 1)


def test_frames_become_float_in_minus_half_half_only_inside() -> None:
    frames = torch.zeros(2, 3, 4, 4, 3, dtype=torch.uint8)
    frames[1] = 255
    x = frames_to_float(frames)
    assert x.shape == (2, 9, 4, 4)
    assert x[0].min().item() == -0.5 and x[1].max().item() == 0.5
    with pytest.raises(TypeError, match="uint8"):
        frames_to_float(frames.float())
    with pytest.raises(TypeError, match="uint8"):
        ConvEncoder(3, 16)(torch.zeros(1, 3, 16, 16, 3))


def test_channel_layout_round_trips() -> None:
    frames = torch.randint(0, 256, (2, 3, 5, 6, 3), dtype=torch.uint8)
    x = frames_to_float(frames)
    # channel 3·frame + rgb holds frame `frame`, colour `rgb`
    assert torch.equal(x[:, 3 * 2 + 1], frames[:, 2, :, :, 1].float() / 255 - 0.5)
    assert torch.equal(frames_to_uint8(channels_to_frames(x, 3)), frames)


def test_encoder_rejects_frames_of_another_shape() -> None:
    with pytest.raises(ValueError, match="expected"):
        ConvEncoder(4, 16)(torch.zeros(1, 2, 16, 16, 3, dtype=torch.uint8))


def test_identity_encoder_normalises_and_inverts() -> None:
    enc = IdentityEncoder(3)
    x = torch.tensor([[1.0, 10.0, -5.0]])
    assert torch.equal(enc(x), x)
    enc.set_stats(torch.tensor([1.0, 0.0, -5.0]), torch.tensor([2.0, 10.0, 0.0]))
    y = enc(x)
    assert torch.allclose(y, torch.tensor([[0.0, 1.0, 0.0]]))
    assert torch.allclose(enc.denormalize(y), x)
    assert enc.scale[2].item() == 1.0  # a constant dimension keeps scale 1
    enc.set_stats(torch.zeros(3), torch.tensor([1e-4, float("nan"), 2.0]))
    assert enc.scale.tolist() == pytest.approx([1e-2, 1.0, 2.0])
    with pytest.raises(ValueError, match="expected float"):
        enc(torch.zeros(1, 4))
