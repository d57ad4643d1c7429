"""The energy head's adaLN-Zero MLP as Pallas kernels, for batch-1 inference on a GPU.

At batch 1 the head is 16 rows (one per action step) through ~4.6 M parameters: XLA runs each Dense,
LayerNorm, modulation and residual as its own small kernel. Here (width W, depth K):

- ``_embed_kernel``: the input projection of z and the noise embedding's SiLU, both W wide;
- ``_modulation_kernel``: every block's (shift, scale, gate) and the final (shift, scale) in one matmul,
  since they all depend on the noise alone (3 K W + 2 W columns);
- per block, ``_fc1_kernel`` (LayerNorm, modulate, first Dense, SiLU; the product a loop over column
  slices of the MLP chunk's width) and ``_fc2_kernel`` (second Dense, gate, residual);
- ``_out_kernel``: final LayerNorm, modulate, the output Dense (float32, as flax's head).

2 K + 3 launches (9 for the paper's 3 x 512 head), each but the last a grid over column blocks
(``fused_transformer.tuning()``'s, 32: 16 programs per 512-wide Dense), every program writing its own
columns. Same parameters as ``energy_head.EnergyHead`` (adaLN conditioning); the
residual stream and modulations are float32, matmul inputs the compute dtype. Differentiable: the backward
pass is flax's head's. ``EnergyHead`` takes this path under ``impl="pallas"`` for at most ``MAX_ROWS``
(sample, batch, step) rows, flax's above (training batches, vmapped evaluation). Off the GPU the kernels
run in Pallas's interpreter (correct and slow: what the CPU tests check).
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as plgpu

from ejax.model import fused_transformer

MAX_ROWS = 256     # every program reads its weight columns once for all rows: past a few chunks, XLA's GEMMs
OUT_COLS = 16      # the action Dense padded to Triton's smallest matmul width


def pack(params: dict, depth: int, dtype: Any) -> dict:
  """``EnergyHead`` (adaLN) parameters -> the kernels' arrays: the modulation Denses side by side, fc1 / fc2
  stacked per block, the action Dense padded to ``OUT_COLS`` columns, the noise embedding's rows padded to a
  power of two (zero rows: the same function)."""
  blocks = [params[f"block{i}"] for i in range(depth)]
  mods = [b["modulation"] for b in blocks] + [params["final_modulation"]]
  embed_w = params["noise_embed"]["kernel"]
  noise_pad = fused_transformer.padded_size(embed_w.shape[0]) - embed_w.shape[0]
  out_w, out_b = params["output"]["kernel"], params["output"]["bias"]
  return {
      "embed_w": jnp.pad(embed_w, ((0, noise_pad), (0, 0))).astype(dtype),
      "embed_b": jnp.asarray(params["noise_embed"]["bias"], jnp.float32),
      "in_w": jnp.asarray(params["input"]["kernel"], dtype),
      "in_b": jnp.asarray(params["input"]["bias"], jnp.float32),
      "mod_w": jnp.concatenate([m["kernel"] for m in mods], axis=1).astype(dtype),
      "mod_b": jnp.concatenate([m["bias"] for m in mods]).astype(jnp.float32),
      "fc1_w": jnp.stack([b["fc1"]["kernel"] for b in blocks]).astype(dtype),
      "fc1_b": jnp.stack([b["fc1"]["bias"] for b in blocks]).astype(jnp.float32),
      "fc2_w": jnp.stack([b["fc2"]["kernel"] for b in blocks]).astype(dtype),
      "fc2_b": jnp.stack([b["fc2"]["bias"] for b in blocks]).astype(jnp.float32),
      "out_w": jnp.pad(out_w, ((0, 0), (0, OUT_COLS - out_w.shape[1]))).astype(jnp.float32),
      "out_b": jnp.pad(out_b, (0, OUT_COLS - out_b.shape[0])).astype(jnp.float32),
  }


def _silu(x):
  return x / (1.0 + jnp.exp(-x))


def _embed_kernel(z_ref, noise_ref, in_w, in_b, embed_w, embed_b, x_ref, cond_ref):
  x_ref[...] = plgpu.dot(z_ref[...], in_w[...]) + in_b[...][None, :]
  cond = plgpu.dot(noise_ref[...], embed_w[...]) + embed_b[...][None, :]
  cond_ref[...] = _silu(cond).astype(cond_ref.dtype)


def _modulation_kernel(cond_ref, mod_w, mod_b, out_ref):
  out_ref[...] = plgpu.dot(cond_ref[...], mod_w[...]) + mod_b[...][None, :]


def _modulated_dot(x_ref, shift_ref, scale_ref, w, dtype, chunk):
  """modulate(LayerNorm(x), shift, scale) @ w, the LayerNorm's statistics from whole rows, then the
  product as a loop over ``chunk``-column slices of x / shift / scale (and rows of w): small tiles instead
  of three whole (rows, W) float32 arrays in registers, and Triton pipelines the next slice's load."""
  x = x_ref[...]
  mean = jnp.mean(x, axis=-1, keepdims=True)
  xc = x - mean
  rstd = lax.rsqrt(jnp.mean(xc * xc, axis=-1, keepdims=True) + fused_transformer.LN_EPS)

  def step(c, acc):
    cols = pl.ds(c * chunk, chunk)
    h = (x_ref[:, cols] - mean) * rstd * (1.0 + scale_ref[:, cols]) + shift_ref[:, cols]
    return acc + plgpu.dot(h.astype(dtype), w[cols, :])

  acc = jnp.zeros((x.shape[0], w.shape[1]), jnp.float32)
  return lax.fori_loop(0, x.shape[1] // chunk, step, acc)


def _fc1_kernel(x_ref, shift_ref, scale_ref, w, b, h_ref, *, dtype, chunk):
  h = _modulated_dot(x_ref, shift_ref, scale_ref, w, dtype, chunk)
  h_ref[...] = _silu(h + b[...][None, :]).astype(h_ref.dtype)


def _fc2_kernel(x_ref, h_ref, gate_ref, w, b, out_ref):
  out_ref[...] = x_ref[...] + gate_ref[...] * (plgpu.dot(h_ref[...], w[...]) + b[...][None, :])


def _out_kernel(x_ref, shift_ref, scale_ref, w, b, out_ref, *, chunk):
  out_ref[...] = _modulated_dot(x_ref, shift_ref, scale_ref, w, jnp.float32, chunk) + b[...][None, :]


def _fused(packed, z_RxD, noise_RxN, dtype, interpret):
  rows = z_RxD.shape[0]
  depth, width = packed["fc1_w"].shape[:2]
  knobs = fused_transformer.tuning()
  cols, chunk = min(knobs["cols"], width), min(knobs["mlp_chunk"], width)
  padded = fused_transformer.padded_size(rows)
  pad_rows = lambda a: jnp.pad(a, ((0, padded - rows), (0, 0)))  # noqa: E731
  z = pad_rows(z_RxD).astype(dtype)
  noise = pad_rows(jnp.pad(noise_RxN, ((0, 0), (0, packed["embed_w"].shape[0] - noise_RxN.shape[1]))))
  noise = noise.astype(dtype)
  extra = fused_transformer.launch_options(interpret, knobs)
  if not extra["interpret"]:
    fused_transformer.check_shapes(z.shape[1], 1, width)
  f32 = jnp.float32
  grid = (width // cols,)
  whole = lambda a: pl.BlockSpec(a.shape, lambda j, n=a.ndim: (0,) * n)  # noqa: E731
  col = pl.BlockSpec((padded, cols), lambda j: (0, j))
  wcol = lambda k: pl.BlockSpec((k, cols), lambda j: (0, j))  # noqa: E731  a (k, W) kernel's column block
  bcol = pl.BlockSpec((cols,), lambda j: (j,))
  x, cond = pl.pallas_call(
      _embed_kernel, grid=grid,
      in_specs=[whole(z), whole(noise), wcol(z.shape[1]), bcol, wcol(noise.shape[1]), bcol],
      out_specs=[col, col],
      out_shape=[jax.ShapeDtypeStruct((padded, width), f32), jax.ShapeDtypeStruct((padded, width), dtype)],
      **extra,
  )(z, noise, packed["in_w"], packed["in_b"], packed["embed_w"], packed["embed_b"])
  num_mod = packed["mod_w"].shape[1]
  mods = pl.pallas_call(
      _modulation_kernel, grid=(num_mod // cols,),
      in_specs=[whole(cond), wcol(width), bcol], out_specs=col,
      out_shape=jax.ShapeDtypeStruct((padded, num_mod), f32), **extra,
  )(cond, packed["mod_w"], packed["mod_b"])
  # mods' columns: block k's shift, scale, gate (W each), then the final shift and scale
  part = lambda idx: pl.BlockSpec((padded, width), lambda j, idx=idx: (0, idx))  # noqa: E731  a whole W part
  for k in range(depth):
    blk_w = pl.BlockSpec((None, width, cols), lambda j, k=k: (k, 0, j))
    blk_b = pl.BlockSpec((None, cols), lambda j, k=k: (k, j))
    h = pl.pallas_call(
        functools.partial(_fc1_kernel, dtype=dtype, chunk=chunk), grid=grid,
        in_specs=[whole(x), part(3 * k), part(3 * k + 1), blk_w, blk_b], out_specs=col,
        out_shape=jax.ShapeDtypeStruct((padded, width), dtype), **extra,
    )(x, mods, mods, packed["fc1_w"], packed["fc1_b"])
    gate = pl.BlockSpec((padded, cols), lambda j, base=(3 * k + 2) * width // cols: (0, base + j))
    x = pl.pallas_call(
        _fc2_kernel, grid=grid,
        in_specs=[col, whole(h), gate, blk_w, blk_b], out_specs=col,
        out_shape=jax.ShapeDtypeStruct((padded, width), f32), **extra,
    )(x, h, mods, packed["fc2_w"], packed["fc2_b"])
  out = pl.pallas_call(
      functools.partial(_out_kernel, chunk=chunk), grid=(1,),
      in_specs=[whole(x), part(3 * depth), part(3 * depth + 1), whole(packed["out_w"]),
                whole(packed["out_b"])],
      out_specs=pl.BlockSpec((padded, OUT_COLS), lambda j: (0, 0)),
      out_shape=jax.ShapeDtypeStruct((padded, OUT_COLS), f32), **extra,
  )(x, mods, mods, packed["out_w"], packed["out_b"])
  return out[:rows]


@functools.partial(jax.custom_vjp, nondiff_argnums=(3, 4))
def apply(params: dict, z: jax.Array, noise: jax.Array, flax_head: Any, interpret: bool | None = None):
  """``flax_head`` (an ``EnergyHead``, adaLN) on its ``params``: z (..., D) and noise (..., N), broadcast
  against each other as the head does -> (..., A) float32."""
  return _forward(params, z, noise, flax_head, interpret)


def _forward(params, z, noise, flax_head, interpret):
  lead = jnp.broadcast_shapes(z.shape[:-1], noise.shape[:-1])
  z_RxD = jnp.broadcast_to(z, lead + z.shape[-1:]).reshape(-1, z.shape[-1])
  noise_RxN = jnp.broadcast_to(noise, lead + noise.shape[-1:]).reshape(-1, noise.shape[-1])
  packed = pack(params, flax_head.depth, flax_head.dtype)
  out = _fused(packed, z_RxD, noise_RxN, flax_head.dtype, interpret)
  return out[:, :flax_head.action_dim].reshape(lead + (flax_head.action_dim,))


def _apply_fwd(params, z, noise, flax_head, interpret):
  return _forward(params, z, noise, flax_head, interpret), (params, z, noise)


def _apply_bwd(flax_head, interpret, res, g):
  params, z, noise = res
  _, vjp = jax.vjp(lambda p, z, n: flax_head.apply({"params": p}, z, n), params, z, noise)
  return vjp(g)


apply.defvjp(_apply_fwd, _apply_bwd)


def rows(z: jax.Array, noise: jax.Array) -> int:
  """How many (sample, batch, step) rows the head computes for these inputs."""
  return int(np.prod(jnp.broadcast_shapes(z.shape[:-1], noise.shape[:-1])))
