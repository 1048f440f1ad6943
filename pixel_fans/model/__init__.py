"""The FN-VAE world model (appendix D): masks, factored dynamics, change factors, decoders,
losses and the learned graph, for stacked pixels and symbolic states through the same classes."""

from pixel_fans.envs.graph_paths import reward_ancestors, theta_ancestors
from pixel_fans.model.batch import BATCH_KEYS, check_batch
from pixel_fans.model.config import PRESETS, FNVAEConfig, ModelDims, resolve_dims
from pixel_fans.model.fnvae import FNVAE
from pixel_fans.model.graph import LearnedGraph, MaskData
from pixel_fans.model.masks import GraphMasks, gumbel_sigmoid
from pixel_fans.model.types import (
    Carry,
    FactorOutput,
    LossOutput,
    SequenceOutput,
    StateOutput,
    StepOutput,
)

__all__ = [
    "BATCH_KEYS",
    "FNVAE",
    "PRESETS",
    "Carry",
    "FNVAEConfig",
    "FactorOutput",
    "GraphMasks",
    "LearnedGraph",
    "LossOutput",
    "MaskData",
    "ModelDims",
    "SequenceOutput",
    "StateOutput",
    "StepOutput",
    "check_batch",
    "gumbel_sigmoid",
    "resolve_dims",
    "reward_ancestors",
    "theta_ancestors",
]
