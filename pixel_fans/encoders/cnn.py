"""The 5-layer CNN over k stacked frames (D.4) and its transposed decoder.

Layers have 32, 64, 128, 256, 256 filters with kernels 5, 3, 3, 3, 4 (appendix D.4). The spatial
sizes are computed from the image size, never hard-coded: the first four layers halve the size
("same" padding, stride 2) while it is at least 8 px and keep it otherwise (stride 1), and the
last layer is a valid 4×4 convolution. That gives a feature map of

    image   16  32  64  84  128
    map      1   1   1   3    5      (× 256 channels)

and the decoder mirrors it exactly (output padding chosen per layer so odd sizes such as 84 → 42
→ 21 → 11 come back to 84).

Frames enter as uint8 `(..., k, H, W, 3)` (newest frame last, as the envs give them) and become
float only here: `frames_to_float` maps them to [-0.5, 0.5] (x / 255 - 0.5) and stacks the k
frames on the channel axis as `(..., 3k, H, W)` with channel `3·frame + rgb`. The decoder returns
frames in the same [-0.5, 0.5] units, shaped `(..., k, H, W, 3)`; `frames_to_uint8` maps them back.

Where the feature map is 1×1 (images up to 64 px), the encoder's last convolution and the
decoder's first transposed convolution are computed as the matrix products they are, with the
same weights: CPU convolution kernels run these shapes about 4× slower than a matmul.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

FILTERS = (32, 64, 128, 256, 256)
KERNELS = (5, 3, 3, 3, 4)
MIN_IMAGE_SIZE = 8
"""Smallest square image the encoder takes: the last layer needs a 4×4 map."""


@dataclass(frozen=True)
class ConvGeometry:
    """Per-layer strides, paddings and spatial sizes for one image size."""

    image_size: int
    strides: tuple[int, ...]
    paddings: tuple[int, ...]
    sizes: tuple[int, ...]
    """Spatial size after each layer (the input size is `image_size`)."""

    @property
    def out_size(self) -> int:
        """Side of the final feature map."""
        return self.sizes[-1]


def conv_geometry(image_size: int, kernels: Sequence[int] = KERNELS) -> ConvGeometry:
    """The layer geometry for a square `image_size`; raises `ValueError` if it is too small."""
    if image_size < MIN_IMAGE_SIZE:
        raise ValueError(
            f"image size {image_size} is too small for the CNN encoder: use at least "
            f"{MIN_IMAGE_SIZE} px (16, 32, 64, 84 and 128 are tested)"
        )
    strides, paddings, sizes = [], [], []
    size = image_size
    for index, kernel in enumerate(kernels):
        last = index == len(kernels) - 1
        if last:
            stride, padding = 1, 0
        else:
            stride, padding = (2 if size >= MIN_IMAGE_SIZE else 1), kernel // 2
        size = (size + 2 * padding - kernel) // stride + 1
        if size < 1:
            raise ValueError(f"image size {image_size} leaves no feature map after layer {index}")
        strides.append(stride)
        paddings.append(padding)
        sizes.append(size)
    return ConvGeometry(image_size, tuple(strides), tuple(paddings), tuple(sizes))


def frames_to_float(frames: torch.Tensor) -> torch.Tensor:
    """uint8 `(..., k, H, W, 3)` → float `(..., 3k, H, W)` in [-0.5, 0.5]."""
    if frames.dtype != torch.uint8:
        raise TypeError(f"frames must be uint8 (..., k, H, W, 3), got {frames.dtype}")
    *lead, k, h, w, c = frames.shape
    x = frames.to(torch.float32).div_(255.0).sub_(0.5)
    return x.permute(*range(len(lead)), -4, -1, -3, -2).reshape(*lead, k * c, h, w)


def channels_to_frames(x: torch.Tensor, frame_stack: int) -> torch.Tensor:
    """float `(..., 3k, H, W)` → `(..., k, H, W, 3)` (the inverse layout of `frames_to_float`)."""
    *lead, kc, h, w = x.shape
    x = x.reshape(*lead, frame_stack, kc // frame_stack, h, w)
    return x.permute(*range(len(lead)), -4, -2, -1, -3)


def frames_to_uint8(frames: torch.Tensor) -> torch.Tensor:
    """Decoded frames in [-0.5, 0.5] → uint8 (for viewing)."""
    return ((frames + 0.5).clamp(0.0, 1.0) * 255.0).round().to(torch.uint8)


class ConvEncoder(nn.Module):
    """uint8 frames `(..., k, H, W, 3)` → features `(..., feature_dim)`."""

    def __init__(
        self,
        frame_stack: int,
        image_size: int,
        filters: Sequence[int] = FILTERS,
        kernels: Sequence[int] = KERNELS,
    ) -> None:
        super().__init__()
        if len(filters) != len(kernels):
            raise ValueError(f"{len(filters)} filter counts for {len(kernels)} kernels")
        self.frame_stack = frame_stack
        self.image_size = image_size
        self.geometry = conv_geometry(image_size, kernels)
        layers: list[nn.Module] = []
        channels = 3 * frame_stack
        for out, kernel, stride, pad in zip(
            filters, kernels, self.geometry.strides, self.geometry.paddings, strict=True
        ):
            layers += [nn.Conv2d(channels, out, kernel, stride, pad), nn.ELU()]
            channels = out
        self.net = nn.Sequential(*layers)
        self.out_channels = channels
        self.feature_dim = channels * self.geometry.out_size**2

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        expected = (self.frame_stack, self.image_size, self.image_size, 3)
        if tuple(frames.shape[-4:]) != expected:
            raise ValueError(
                f"frames have shape {tuple(frames.shape)}, expected (..., {expected}) uint8; "
                "build the model from the EnvSpec of the env that made them"
            )
        lead = frames.shape[:-4]
        x = frames_to_float(frames).reshape(-1, 3 * self.frame_stack, *frames.shape[-3:-1])
        if self.geometry.out_size > 1:
            return self.net(x).reshape(*lead, self.feature_dim)
        *hidden, last, activation = self.net
        for layer in hidden:
            x = layer(x)
        assert isinstance(last, nn.Conv2d)  # a valid conv over the whole map: a linear map
        x = activation(F.linear(x.flatten(1), last.weight.flatten(1), last.bias))
        return x.reshape(*lead, self.feature_dim)


class ConvDecoder(nn.Module):
    """Latent `(..., latent_dim)` → frames `(..., k, H, W, 3)` in [-0.5, 0.5] (the transpose)."""

    def __init__(
        self,
        latent_dim: int,
        frame_stack: int,
        image_size: int,
        filters: Sequence[int] = FILTERS,
        kernels: Sequence[int] = KERNELS,
    ) -> None:
        super().__init__()
        self.frame_stack = frame_stack
        self.image_size = image_size
        geometry = conv_geometry(image_size, kernels)
        self.geometry = geometry
        self.in_channels = filters[-1]
        self.project = nn.Linear(latent_dim, filters[-1] * geometry.out_size**2)
        inputs = (image_size, *geometry.sizes[:-1])
        outs = (*filters[:-1][::-1], 3 * frame_stack)
        layers: list[nn.Module] = []
        channels = filters[-1]
        for layer in reversed(range(len(kernels))):
            kernel, stride, pad = kernels[layer], geometry.strides[layer], geometry.paddings[layer]
            size_in, target = geometry.sizes[layer], inputs[layer]
            extra = target - ((size_in - 1) * stride - 2 * pad + kernel)
            out = outs[len(kernels) - 1 - layer]
            layers.append(nn.ConvTranspose2d(channels, out, kernel, stride, pad, extra))
            if layer > 0:
                layers.append(nn.ELU())
            channels = out
        self.net = nn.Sequential(*layers)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        lead = latent.shape[:-1]
        side = self.geometry.out_size
        x = self.project(latent.reshape(-1, latent.shape[-1]))
        if side > 1:
            x = self.net(x.reshape(-1, self.in_channels, side, side))
        else:
            first, *rest = self.net
            # from a 1×1 map: a linear map
            assert isinstance(first, nn.ConvTranspose2d) and first.bias is not None
            x = x @ first.weight.flatten(1)  # (N, in) @ (in, out·kh·kw)
            x = x.reshape(-1, *first.weight.shape[1:]) + first.bias[:, None, None]
            for layer in rest:
                x = layer(x)
        x = x.reshape(*lead, 3 * self.frame_stack, self.image_size, self.image_size)
        return channels_to_frames(x, self.frame_stack)
