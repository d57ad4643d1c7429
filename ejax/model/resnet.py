"""Image encoder: ResNet-18 with GroupNorm and spatial-softmax keypoints (Diffusion Policy's recipe,
trained from scratch).

Diffusion Policy replaces the torchvision ResNet-18's BatchNorm by GroupNorm (groups = channels / 16,
so statistics never mix samples: batch size and sharding do not change the function) and its global
average pool by a spatial softmax that turns each of ``num_keypoints`` feature maps into an expected
(x, y) position, which keeps *where* things are in the frame.

``(B, H, W, C) float in [0, 1] -> (B, feature_dim)``.

How each convolution is computed is a choice with the same parameters (``conv_impl``, CONV_IMPLS):
``"xla"`` is ``lax.conv_general_dilated`` (cuDNN's convolution kernels on a GPU); ``"gemm"`` gathers each
output pixel's window into one row (shifted, strided slices of the padded input: one fusion) and multiplies
by the kernel reshaped to (kh * kw * C_in, C_out), i.e. one GEMM per convolution. On a GPU the GEMMs and
fusions join XLA's CUDA graphs (command buffers), while a cuDNN convolution is not a command-buffer command
and splits the graph around itself; what that costs a batch-1 call is what ``latency_actor.sh``'s
``image_gemm`` part measures (benchmarks/RESULTS.md).
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

STAGES = ((64, 1), (128, 2), (256, 2), (512, 2))  # (channels, stride of the first block)
CONV_IMPLS = ("xla", "gemm")


def conv_gemm(x_BxHxWxC: jax.Array, kernel_KhxKwxCxO: jax.Array, stride: int, padding: int) -> jax.Array:
  """The convolution of ``nn.Conv`` (NHWC, symmetric zero padding, no dilation) as one GEMM over the
  gathered windows: (B, H, W, C) x (kh, kw, C, O) -> (B, Ho, Wo, O)."""
  kh, kw, c, o = kernel_KhxKwxCxO.shape
  x = jnp.pad(x_BxHxWxC, ((0, 0), (padding, padding), (padding, padding), (0, 0)))
  ho = (x.shape[1] - kh) // stride + 1
  wo = (x.shape[2] - kw) // stride + 1
  windows = [x[:, i:i + stride * (ho - 1) + 1:stride, j:j + stride * (wo - 1) + 1:stride, :]
             for i in range(kh) for j in range(kw)]  # the kernel's taps, in its (kh, kw) order
  cols_BxHoxWoxKC = jnp.concatenate(windows, axis=-1)  # a 1x1 kernel's one window: XLA drops the concat
  # The windows are materialised before the GEMM: XLA:GPU otherwise fuses these strided slices and their
  # concatenate into a Triton GEMM and aborts compiling it (H100, 2026-12-24: triton_tiling_propagation.cc
  # "Check failed: subdim_size_accumulator == dim_size (121 vs. 21)", the 21 -> 11 stride-2 layer; with
  # --xla_gpu_enable_triton_gemm=false the same model compiled and ran). The barrier keeps the gather
  # out of the GEMM's fusion; it changes no value.
  cols_BxHoxWoxKC = jax.lax.optimization_barrier(cols_BxHoxWoxKC)
  return jnp.dot(cols_BxHoxWoxKC, kernel_KhxKwxCxO.reshape(kh * kw * c, o))


class GemmConv(nn.Module):
  """``nn.Conv``'s parameters (``kernel`` (kh, kw, C_in, C_out), its initialiser, optional zero ``bias``)
  computed by ``conv_gemm``."""
  features: int
  kernel_size: int
  stride: int = 1
  padding: int = 0
  use_bias: bool = True
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x):
    k = self.kernel_size
    kernel = self.param("kernel", nn.initializers.lecun_normal(), (k, k, x.shape[-1], self.features))
    y = conv_gemm(x.astype(self.dtype), kernel.astype(self.dtype), self.stride, self.padding)
    if self.use_bias:
      y = y + self.param("bias", nn.initializers.zeros, (self.features,)).astype(self.dtype)
    return y


def conv(features: int, kernel_size: int, stride: int = 1, padding: int = 0, use_bias: bool = True,
         dtype=jnp.float32, impl: str = "xla", name: str | None = None) -> nn.Module:
  """A square-kernel convolution computed by ``impl`` (CONV_IMPLS), its parameters at ``name`` the same
  under either, so a checkpoint trained with one runs with the other."""
  if impl == "xla":
    return nn.Conv(features, (kernel_size, kernel_size), (stride, stride), padding=padding,
                   use_bias=use_bias, dtype=dtype, name=name)
  if impl == "gemm":
    return GemmConv(features, kernel_size, stride, padding, use_bias, dtype, name=name)
  raise ValueError(f"unknown model.image_conv_impl {impl!r}; valid: {CONV_IMPLS}")


def group_norm(channels: int, dtype) -> nn.GroupNorm:
  return nn.GroupNorm(num_groups=max(channels // 16, 1), dtype=dtype)


class BasicBlock(nn.Module):
  channels: int
  stride: int = 1
  dtype: Any = jnp.float32
  conv_impl: str = "xla"

  @nn.compact
  def __call__(self, x):
    h = conv(self.channels, 3, self.stride, 1, False, self.dtype, self.conv_impl, name="conv1")(x)
    h = nn.relu(group_norm(self.channels, self.dtype)(h))
    h = conv(self.channels, 3, 1, 1, False, self.dtype, self.conv_impl, name="conv2")(h)
    h = group_norm(self.channels, self.dtype)(h)
    if self.stride != 1 or x.shape[-1] != self.channels:
      x = conv(self.channels, 1, self.stride, 0, False, self.dtype, self.conv_impl, name="downsample")(x)
      x = group_norm(self.channels, self.dtype)(x)
    return nn.relu(x + h)


class SpatialSoftmax(nn.Module):
  """(B, h, w, C) -> (B, 2 * num_keypoints): expected (x, y) in [-1, 1] of each keypoint map."""
  num_keypoints: int = 32
  dtype: Any = jnp.float32
  conv_impl: str = "xla"

  @nn.compact
  def __call__(self, feat_BxHxWxC):
    maps = conv(self.num_keypoints, 1, dtype=self.dtype, impl=self.conv_impl, name="keypoints")(feat_BxHxWxC)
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
  conv_impl: str = "xla"  # CONV_IMPLS: how the convolutions are computed (same parameters)

  @nn.compact
  def __call__(self, img_BxHxWxC):
    x = (img_BxHxWxC - 0.5) / 0.5  # [0, 1] -> [-1, 1]
    x = conv(self.stages[0][0], 7, 2, 3, False, self.dtype, self.conv_impl, name="stem")(x.astype(self.dtype))
    x = nn.relu(group_norm(self.stages[0][0], self.dtype)(x))
    x = nn.max_pool(x, (3, 3), (2, 2), padding=((1, 1), (1, 1)))
    for i, (channels, stride) in enumerate(self.stages):
      x = BasicBlock(channels, stride, self.dtype, self.conv_impl, name=f"stage{i}_block0")(x)
      x = BasicBlock(channels, 1, self.dtype, self.conv_impl, name=f"stage{i}_block1")(x)
    kp = SpatialSoftmax(self.num_keypoints, self.dtype, self.conv_impl, name="spatial_softmax")(x)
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
