"""The whole transformer stack as one Pallas kernel, for batch-1 inference on a GPU.

At batch 1 the 8 x 256 backbone is ~2 MFLOP per layer: XLA's ~20 kernels per block (LayerNorms, GEMMs,
softmax, residuals) each take a microsecond or two of launch-bound time, ~170 per policy call
(``benchmarks/RESULTS.md``, batch-1 latency). Here one program per sequence keeps the residual stream in
registers and walks the layers: LayerNorm, per-head q/k/v, masked softmax attention, the output projection,
the MLP in column chunks, all in one launch, the weights read once from HBM (bf16: 1.5 MB per layer).

Every program reads all the weights, so this is for a control loop's few sequences: ``Transformer`` takes
this path only up to ``MAX_BATCH`` sequences and flax's above (training batches, vmapped evaluation).

Same parameters as ``transformer.Transformer`` (flax's LayerNorm / MultiHeadDotProductAttention / Dense
names): ``pack`` restacks them per layer. Inference only (no dropout). The sequence is padded to a power of
two (Triton's tensors), padded keys masked out. Accumulation, LayerNorm statistics and the residual stream
are float32; matmul inputs are the compute dtype. Off the GPU the kernel runs in Pallas's interpreter
(correct and slow: what the CPU tests check).
"""

from __future__ import annotations

import functools
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as plgpu

LN_EPS = 1e-6       # flax.linen.LayerNorm's default
MASKED = -1e30      # a masked score: finite, so a padded row's softmax stays finite
MLP_CHUNK = 128     # MLP hidden columns per step (the 4 x 256 hidden layer would not fit in registers)
MAX_BATCH = 16      # each sequence's program reads every weight: past a few sequences XLA's GEMMs are faster

WEIGHTS = ("ln1_s", "ln1_b", "wq", "bq", "wk", "bk", "wv", "bv", "wo", "bo", "ln2_s", "ln2_b",
           "w1", "b1", "w2", "b2", "lnf_s", "lnf_b")


def pack(params: dict, depth: int, dtype: Any) -> dict:
  """``transformer.Transformer`` parameters -> per-layer stacks: wq/wk/wv (depth, H, D, dh), wo (depth, H,
  dh, D), w1 (depth, D, M), w2 (depth, M, D) in ``dtype``; LayerNorm and bias vectors float32."""
  blocks = [params[f"block{i}"] for i in range(depth)]

  def stack(fn, as_dtype=jnp.float32):
    return jnp.stack([jnp.asarray(fn(b), as_dtype) for b in blocks])

  attn = lambda b, name: b["attn"][name]  # noqa: E731
  out = {
      "ln1_s": stack(lambda b: b["ln_attn"]["scale"]), "ln1_b": stack(lambda b: b["ln_attn"]["bias"]),
      "ln2_s": stack(lambda b: b["ln_mlp"]["scale"]), "ln2_b": stack(lambda b: b["ln_mlp"]["bias"]),
      "wo": stack(lambda b: attn(b, "out")["kernel"], dtype), "bo": stack(lambda b: attn(b, "out")["bias"]),
      "w1": stack(lambda b: b["fc1"]["kernel"], dtype), "b1": stack(lambda b: b["fc1"]["bias"]),
      "w2": stack(lambda b: b["fc2"]["kernel"], dtype), "b2": stack(lambda b: b["fc2"]["bias"]),
      "lnf_s": jnp.asarray(params["ln_out"]["scale"], jnp.float32),
      "lnf_b": jnp.asarray(params["ln_out"]["bias"], jnp.float32),
  }
  for name, short in (("query", "q"), ("key", "k"), ("value", "v")):
    # flax's (D, H, dh) kernel -> (H, D, dh): each head's block is contiguous
    out[f"w{short}"] = stack(lambda b, n=name: jnp.moveaxis(attn(b, n)["kernel"], 1, 0), dtype)
    out[f"b{short}"] = stack(lambda b, n=name: attn(b, n)["bias"])
  return out


def _layer_norm(x, scale, bias):
  mean = jnp.mean(x, axis=-1, keepdims=True)
  xc = x - mean
  var = jnp.mean(xc * xc, axis=-1, keepdims=True)
  return xc * lax.rsqrt(var + LN_EPS) * scale[None, :] + bias[None, :]


def _gelu(x):
  """flax.linen.gelu's default (the tanh approximation)."""
  return 0.5 * x * (1.0 + jnp.tanh(np.sqrt(2.0 / np.pi) * (x + 0.044715 * x * x * x)))


def _kernel(x_ref, bias_ref, *refs, depth: int, num_heads: int, dtype: Any, chunk: int):
  w = dict(zip(WEIGHTS, refs[:-1]))
  out_ref = refs[-1]
  head_dim = w["wq"].shape[-1]
  hidden = w["w1"].shape[-1]
  scale = 1.0 / np.sqrt(head_dim)
  score_bias = bias_ref[...]

  # heads and MLP chunks are loops (not unrolled) so that Triton pipelines the next weight tile's load
  # behind this one's arithmetic (num_stages)
  def layer(i, x):
    h = _layer_norm(x, w["ln1_s"][i, :], w["ln1_b"][i, :]).astype(dtype)

    def head(hd, attn):
      q = plgpu.dot(h, w["wq"][i, hd, :, :]) + w["bq"][i, hd, :][None, :]
      k = plgpu.dot(h, w["wk"][i, hd, :, :]) + w["bk"][i, hd, :][None, :]
      v = plgpu.dot(h, w["wv"][i, hd, :, :]) + w["bv"][i, hd, :][None, :]
      s = plgpu.dot((q * scale).astype(dtype), k.astype(dtype), trans_b=True) + score_bias
      p = jnp.exp(s - jnp.max(s, axis=-1, keepdims=True))
      p = p / jnp.sum(p, axis=-1, keepdims=True)
      o = plgpu.dot(p.astype(dtype), v.astype(dtype))
      return attn + plgpu.dot(o.astype(dtype), w["wo"][i, hd, :, :])

    x = x + lax.fori_loop(0, num_heads, head, jnp.zeros_like(x)) + w["bo"][i, :][None, :]
    h = _layer_norm(x, w["ln2_s"][i, :], w["ln2_b"][i, :]).astype(dtype)

    def mlp_chunk(c, mlp):
      cols = pl.ds(c * chunk, chunk)
      a = _gelu(plgpu.dot(h, w["w1"][i, :, cols]) + w["b1"][i, cols][None, :])
      return mlp + plgpu.dot(a.astype(dtype), w["w2"][i, cols, :])

    return x + lax.fori_loop(0, hidden // chunk, mlp_chunk, jnp.zeros_like(x)) + w["b2"][i, :][None, :]

  x = lax.fori_loop(0, depth, layer, x_ref[...].astype(jnp.float32))
  out_ref[...] = _layer_norm(x, w["lnf_s"][...], w["lnf_b"][...]).astype(out_ref.dtype)


def tuning() -> dict:
  """Triton's launch settings and the MLP chunk (EJAX_PALLAS_WARPS / _STAGES / _MLP_CHUNK override them, for
  benchmarks/latency.py to sweep; read when a graph is traced). The default, 8 warps and 2 stages, was the
  fastest of latency_actor.sh's sweep on an H200 (2026-12-23); 3 stages need 287 kB of shared memory, more
  than the 227 kB an H100 or H200 SM has, and fail to launch."""
  env = os.environ.get
  return {"num_warps": int(env("EJAX_PALLAS_WARPS", 8)), "num_stages": int(env("EJAX_PALLAS_STAGES", 2)),
          "mlp_chunk": int(env("EJAX_PALLAS_MLP_CHUNK", MLP_CHUNK))}


def check_shapes(width: int, num_heads: int, hidden: int) -> None:
  """Triton's tensor dimensions are powers of two, and its matmuls at least 16 wide."""
  head_dim = width // num_heads
  for name, n in (("width", width), ("width / num_heads", head_dim), ("MLP hidden", hidden)):
    if n < 16 or n & (n - 1):
      raise ValueError(f"the fused Pallas transformer needs {name} a power of two >= 16, got {n} "
                       f"(width {width}, {num_heads} heads); use model.attention_impl='flax'")


def reference(packed: dict, x_BxLxD: jax.Array, mask_LxL: jax.Array, dtype: Any = jnp.float32) -> jax.Array:
  """The kernel's arithmetic in plain jnp on the packed weights (its gradient is the kernel's backward)."""
  depth, num_heads, _, head_dim = packed["wq"].shape
  bias_LxL = jnp.where(jnp.asarray(mask_LxL, bool), 0.0, MASKED)
  mm = lambda a, b: jnp.matmul(a.astype(dtype), b.astype(dtype), preferred_element_type=jnp.float32)  # noqa
  x = x_BxLxD.astype(jnp.float32)
  for i in range(depth):
    h = _layer_norm(x, packed["ln1_s"][i], packed["ln1_b"][i])
    q, k, v = (mm(h[:, None], packed[f"w{n}"][i]) + packed[f"b{n}"][i][:, None] for n in "qkv")  # (B,H,L,dh)
    s = mm(q / np.sqrt(head_dim), jnp.swapaxes(k, -1, -2)) + bias_LxL
    o = mm(jax.nn.softmax(s, axis=-1), v)
    x = x + jnp.einsum("bhld,hde->ble", o.astype(dtype), packed["wo"][i].astype(dtype),
                       preferred_element_type=jnp.float32) + packed["bo"][i]
    h = _layer_norm(x, packed["ln2_s"][i], packed["ln2_b"][i])
    x = x + mm(_gelu(mm(h, packed["w1"][i]) + packed["b1"][i]), packed["w2"][i]) + packed["b2"][i]
  return _layer_norm(x, packed["lnf_s"], packed["lnf_b"]).astype(dtype)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3, 4, 5))
def apply(packed: dict, x_BxLxD: jax.Array, mask_LxL: jax.Array, num_heads: int, dtype: Any = jnp.float32,
          interpret: bool | None = None) -> jax.Array:
  """(B, L, D) tokens -> (B, L, D) after every block and the final LayerNorm, as ``Transformer``.
  Differentiable (the backward pass is ``reference``'s), so a run may train with it where dropout is 0."""
  return _fused(packed, x_BxLxD, mask_LxL, num_heads, dtype, interpret)


def _apply_fwd(packed, x_BxLxD, mask_LxL, num_heads, dtype, interpret):
  return _fused(packed, x_BxLxD, mask_LxL, num_heads, dtype, interpret), (packed, x_BxLxD, mask_LxL)


def _apply_bwd(num_heads, dtype, interpret, res, g):
  packed, x_BxLxD, mask_LxL = res
  _, vjp = jax.vjp(lambda p, x: reference(p, x, mask_LxL, dtype), packed, x_BxLxD)
  return (*vjp(g), None)


apply.defvjp(_apply_fwd, _apply_bwd)


def _fused(packed, x_BxLxD, mask_LxL, num_heads, dtype, interpret):
  batch, length, width = x_BxLxD.shape
  depth = packed["wq"].shape[0]
  if interpret is None:
    interpret = jax.default_backend() != "gpu"
  if not interpret:
    check_shapes(width, num_heads, packed["w1"].shape[-1])
  padded = max(16, int(pl.next_power_of_2(length)))
  x_BxPxD = jnp.pad(x_BxLxD, ((0, 0), (0, padded - length), (0, 0)))
  mask_PxP = jnp.zeros((padded, padded), bool).at[:length, :length].set(jnp.asarray(mask_LxL, bool))
  bias_PxP = jnp.where(mask_PxP, 0.0, MASKED).astype(jnp.float32)
  weights = [packed[name] for name in WEIGHTS]
  whole = lambda a: pl.BlockSpec(a.shape, lambda b, n=a.ndim: (0,) * n)  # noqa: E731
  seq = pl.BlockSpec((None, padded, width), lambda b: (b, 0, 0))
  knobs = tuning()
  chunk = min(knobs["mlp_chunk"], packed["w1"].shape[-1])
  kernel = functools.partial(_kernel, depth=depth, num_heads=num_heads, dtype=dtype, chunk=chunk)
  extra = {}
  if not interpret:
    extra["compiler_params"] = plgpu.CompilerParams(num_warps=knobs["num_warps"],
                                                    num_stages=knobs["num_stages"])
  out_BxPxD = pl.pallas_call(
      kernel, grid=(batch,), in_specs=[seq, whole(bias_PxP)] + [whole(a) for a in weights], out_specs=seq,
      out_shape=jax.ShapeDtypeStruct(x_BxPxD.shape, dtype), interpret=interpret, **extra,
  )(x_BxPxD, bias_PxP, *weights)
  return out_BxPxD[:, :length]
