"""Observation encoders: one token per observation step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax.numpy as jnp

from ejax.model import resnet


class LowDimEncoder(nn.Module):
  """(B, To, O) -> (B, To, D): an MLP applied to each step (a single Linear when ``hidden`` is empty,
  as DP-T's observation embedding)."""
  width: int
  hidden: Sequence[int] = ()
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, obs_BxTxO):
    x = obs_BxTxO
    for i, h in enumerate(self.hidden):
      x = nn.gelu(nn.Dense(h, dtype=self.dtype, name=f"hidden{i}")(x))
    return nn.Dense(self.width, dtype=self.dtype, name="proj")(x)


class ImageEncoder(nn.Module):
  """``{"lowdim": (B, To, O), "image": (B, To, h, w, C) in [0, 1]}`` -> (B, To, D): one ResNet-18 shared
  by every frame (Diffusion Policy's image recipe), its features beside the low-dim ones (PushT: the
  agent position), then one Linear per step."""
  width: int
  feature_dim: int = 64
  num_keypoints: int = 32
  stages: tuple = resnet.STAGES
  dtype: Any = jnp.float32
  conv_impl: str = "xla"  # resnet.CONV_IMPLS

  @nn.compact
  def __call__(self, obs):
    img_BxTxHxWxC = obs["image"]
    b, t = img_BxTxHxWxC.shape[:2]
    frames = img_BxTxHxWxC.reshape((b * t,) + img_BxTxHxWxC.shape[2:])
    feat_BxTxF = resnet.ResNet18(self.feature_dim, self.num_keypoints, tuple(map(tuple, self.stages)),
                                 self.dtype, self.conv_impl, name="resnet")(frames).reshape(b, t, -1)
    x = jnp.concatenate([feat_BxTxF.astype(self.dtype), obs["lowdim"].astype(self.dtype)], axis=-1)
    return nn.Dense(self.width, dtype=self.dtype, name="proj")(x)
