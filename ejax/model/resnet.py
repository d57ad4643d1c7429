"""Image encoder: ResNet-18 with GroupNorm and spatial-softmax keypoints (Diffusion Policy's recipe,
trained from scratch).

Diffusion Policy replaces the torchvision ResNet-18's BatchNorm by GroupNorm (groups = channels / 16,
so statistics never mix samples: batch size and sharding do not change the function) and its global
average pool by a spatial softmax that turns each of ``num_keypoints`` feature maps into an expected
(x, y) position, which keeps *where* things are in the frame.

``(B, H, W, C) float in [0, 1] -> (B, feature_dim)``.
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

STAGES = ((64, 1), (128, 2), (256, 2), (512, 2))  # (channels, stride of the first block)


def group_norm(channels: int, dtype) -> nn.GroupNorm:
  return nn.GroupNorm(num_groups=max(channels // 16, 1), dtype=dtype)


class BasicBlock(nn.Module):
  channels: int
  stride: int = 1
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x):
    h = nn.Conv(self.channels, (3, 3), (self.stride, self.stride), padding=1, use_bias=False,
                dtype=self.dtype, name="conv1")(x)
    h = nn.relu(group_norm(self.channels, self.dtype)(h))
    h = nn.Conv(self.channels, (3, 3), padding=1, use_bias=False, dtype=self.dtype, name="conv2")(h)
    h = group_norm(self.channels, self.dtype)(h)
    if self.stride != 1 or x.shape[-1] != self.channels:
      x = nn.Conv(self.channels, (1, 1), (self.stride, self.stride), use_bias=False, dtype=self.dtype,
                  name="downsample")(x)
      x = group_norm(self.channels, self.dtype)(x)
    return nn.relu(x + h)


class SpatialSoftmax(nn.Module):
  """(B, h, w, C) -> (B, 2 * num_keypoints): expected (x, y) in [-1, 1] of each keypoint map."""
  num_keypoints: int = 32
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, feat_BxHxWxC):
    maps = nn.Conv(self.num_keypoints, (1, 1), dtype=self.dtype, name="keypoints")(feat_BxHxWxC)
    b, h, w, k = maps.shape
    attn = jax.nn.softmax(maps.reshape(b, h * w, k).astype(jnp.float32), axis=1)
    ys, xs = jnp.meshgrid(jnp.linspace(-1.0, 1.0, h), jnp.linspace(-1.0, 1.0, w), indexing="ij")
    grid_Px2 = jnp.stack([xs.reshape(-1), ys.reshape(-1)], axis=-1)
    kp_BxKx2 = jnp.einsum("bpk,pc->bkc", attn, grid_Px2)
    return kp_BxKx2.reshape(b, 2 * k)


class ResNet18(nn.Module):
  feature_dim: int = 64
  num_keypoints: int = 32
  stages: tuple = STAGES
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, img_BxHxWxC):
    x = (img_BxHxWxC - 0.5) / 0.5  # [0, 1] -> [-1, 1]
    x = nn.Conv(self.stages[0][0], (7, 7), (2, 2), padding=3, use_bias=False, dtype=self.dtype,
                name="stem")(x.astype(self.dtype))
    x = nn.relu(group_norm(self.stages[0][0], self.dtype)(x))
    x = nn.max_pool(x, (3, 3), (2, 2), padding=((1, 1), (1, 1)))
    for i, (channels, stride) in enumerate(self.stages):
      x = BasicBlock(channels, stride, self.dtype, name=f"stage{i}_block0")(x)
      x = BasicBlock(channels, 1, self.dtype, name=f"stage{i}_block1")(x)
    kp = SpatialSoftmax(self.num_keypoints, self.dtype, name="spatial_softmax")(x)
    return nn.Dense(self.feature_dim, dtype=jnp.float32, name="proj")(kp)


def random_crop(key: jax.Array, img_BxHxWxC: jax.Array, crop: tuple[int, int]) -> jax.Array:
  """Training augmentation: an independent random crop per image."""
  b, h, w, c = img_BxHxWxC.shape
  key_y, key_x = jax.random.split(key)
  ys = jax.random.randint(key_y, (b,), 0, h - crop[0] + 1)
  xs = jax.random.randint(key_x, (b,), 0, w - crop[1] + 1)
  def one(img, y, x):
    return jax.lax.dynamic_slice(img, (y, x, 0), (crop[0], crop[1], c))
  return jax.vmap(one)(img_BxHxWxC, ys, xs)


def center_crop(img_BxHxWxC: jax.Array, crop: tuple[int, int]) -> jax.Array:
  """Evaluation: the fixed centre crop (Diffusion Policy's eval_fixed_crop)."""
  h, w = img_BxHxWxC.shape[1:3]
  y, x = (h - crop[0]) // 2, (w - crop[1]) // 2
  return img_BxHxWxC[:, y:y + crop[0], x:x + crop[1]]
