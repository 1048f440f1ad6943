"""Observation encoders: the 5-layer CNN over stacked frames (and its transposed decoder) for
pixels, the identity for symbolic states. uint8 frames become float only inside `ConvEncoder`."""

from pixel_fans.encoders.cnn import (
    FILTERS,
    KERNELS,
    MIN_IMAGE_SIZE,
    ConvDecoder,
    ConvEncoder,
    ConvGeometry,
    channels_to_frames,
    conv_geometry,
    frames_to_float,
    frames_to_uint8,
)
from pixel_fans.encoders.identity import IdentityEncoder

__all__ = [
    "FILTERS",
    "KERNELS",
    "MIN_IMAGE_SIZE",
    "ConvDecoder",
    "ConvEncoder",
    "ConvGeometry",
    "IdentityEncoder",
    "channels_to_frames",
    "conv_geometry",
    "frames_to_float",
    "frames_to_uint8",
]
