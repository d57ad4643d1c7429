"""The transformer stack as Pallas kernels, for batch-1 inference on a GPU.

At batch 1 the 8 x 256 backbone is ~2 MFLOP per layer: XLA's ~20 kernels per block (LayerNorms, GEMMs,
softmax, residuals) each take a microsecond or two of launch-bound time, ~170 per policy call
(``benchmarks/RESULTS.md``, batch-1 latency). Two layouts (``tuning()``, EJAX_PALLAS_LAYOUT):

- ``layers`` (default): four launches per block, each a grid over heads or column blocks so that many SMs
  share the weight reads: LayerNorm + one head's q/k/v + masked softmax attention; the output projection +
  residual; LayerNorm + the MLP's first layer + GELU; its second layer + residual. 32 launches for the 8
  blocks, every program writing its own part of the output (the same result whatever order they run in).
- ``stack``: one program per sequence keeps the residual stream in registers and walks every block in one
  launch. Measured slower than XLA's kernels on an H200 (0.665 against 0.491 ms a call): one SM reads all
  12.6 MB of bf16 weights.

Every program reads its weights once per sequence, so this is for a control loop's few sequences:
``Transformer`` takes this path only up to ``MAX_BATCH`` sequences and flax's above (training batches,
vmapped evaluation).

Same parameters as ``transformer.Transformer`` (flax's LayerNorm / MultiHeadDotProductAttention / Dense
names), which ``apply`` takes as they are: the layers layout hands flax's arrays to its kernels (cast on
load, so weights passed as call arguments cost no copies); ``pack`` restacks them per layer for the stack
layout and for ``reference``, the backward pass. Inference only (no dropout). The sequence is padded to a
power of two (Triton's tensors), padded keys masked out. Accumulation, LayerNorm statistics and the
residual stream are float32; matmul inputs are the compute dtype. Off the GPU the kernels run in Pallas's
interpreter (correct and slow: what the CPU tests check).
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
COLS = 32           # output columns per program of the layers layout's projections (256 / 32 = 8 programs)
MAX_BATCH = 16      # each sequence's programs read every weight: past a few sequences XLA's GEMMs are faster
LAYOUTS = ("layers", "stack")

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
  """The kernels' layout, Triton's launch settings, the MLP chunk, the column block and whether the energy
  head runs as ``fused_head``'s kernels too (EJAX_PALLAS_LAYOUT / _WARPS / _STAGES / _MLP_CHUNK / _COLS /
  _HEAD=0|1 override them, for benchmarks/latency.py to sweep; read when a graph is traced; the head takes
  the warps, stages and column block). ``layers`` (default): four launches per block, each spread over
  heads or column blocks, so many SMs share the weight reads; ``stack``: the whole stack as one program per
  sequence. ``stack``'s 8 warps x 2 stages were the fastest of latency_actor.sh's sweep on an H200
  (2026-12-23: 0.665 ms, slower than flax's 0.491, one SM reading every weight); its 3 stages need 287 kB of
  shared memory, more than the 227 kB of an H100 or H200 SM, and fail to launch. ``layers`` at 8 warps (2
  stages, column block 32, MLP chunk 128) was the fastest of its sweep on an H100 (2026-12-23: 0.543 ms,
  against 0.572-0.604 at 4 warps and flax's 0.496 on the same machine)."""
  env = os.environ.get
  layout = env("EJAX_PALLAS_LAYOUT", "layers")
  if layout not in LAYOUTS:
    raise ValueError(f"EJAX_PALLAS_LAYOUT={layout!r}; valid: {LAYOUTS}")
  warps, stages = 8, 2
  return {"layout": layout, "num_warps": int(env("EJAX_PALLAS_WARPS", warps)),
          "num_stages": int(env("EJAX_PALLAS_STAGES", stages)),
          "mlp_chunk": int(env("EJAX_PALLAS_MLP_CHUNK", MLP_CHUNK)),
          "cols": int(env("EJAX_PALLAS_COLS", COLS)), "head": env("EJAX_PALLAS_HEAD", "1") != "0"}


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
def apply(params: dict, x_BxLxD: jax.Array, mask_LxL: jax.Array, num_heads: int, dtype: Any = jnp.float32,
          interpret: bool | None = None) -> jax.Array:
  """``Transformer``'s ``params`` (block0..., ln_out) on (B, L, D) tokens -> (B, L, D) after every block and
  the final LayerNorm, as ``Transformer``. Differentiable (the backward pass is ``reference``'s on
  ``pack(params)``), so a run may train with it where dropout is 0."""
  return _fused(params, x_BxLxD, mask_LxL, num_heads, dtype, interpret)


def _apply_fwd(params, x_BxLxD, mask_LxL, num_heads, dtype, interpret):
  return _fused(params, x_BxLxD, mask_LxL, num_heads, dtype, interpret), (params, x_BxLxD, mask_LxL)


def _apply_bwd(num_heads, dtype, interpret, res, g):
  params, x_BxLxD, mask_LxL = res
  depth = _depth(params)
  _, vjp = jax.vjp(lambda p, x: reference(pack(p, depth, dtype), x, mask_LxL, dtype), params, x_BxLxD)
  return (*vjp(g), None)


apply.defvjp(_apply_fwd, _apply_bwd)


def _depth(params: dict) -> int:
  return sum(1 for name in params if name.startswith("block"))


def padded_size(n: int) -> int:
  """The power of two >= 16 that Triton's tensors take for ``n`` rows or columns."""
  return max(16, int(pl.next_power_of_2(n)))


def launch_options(interpret: bool | None, knobs: dict) -> dict:
  """``pallas_call``'s interpret flag (the interpreter off the GPU unless told) and, on the GPU, Triton's
  warps and stages from ``tuning()``'s ``knobs``."""
  if interpret is None:
    interpret = jax.default_backend() != "gpu"
  if interpret:
    return {"interpret": True}
  return {"interpret": False, "compiler_params": plgpu.CompilerParams(num_warps=knobs["num_warps"],
                                                                      num_stages=knobs["num_stages"])}


def _fused(params, x_BxLxD, mask_LxL, num_heads, dtype, interpret):
  batch, length, width = x_BxLxD.shape
  knobs = tuning()
  extra = launch_options(interpret, knobs)
  if not extra["interpret"]:
    check_shapes(width, num_heads, params["block0"]["fc1"]["kernel"].shape[-1])
  padded = padded_size(length)
  x_BxPxD = jnp.pad(x_BxLxD, ((0, 0), (0, padded - length), (0, 0)))
  mask_PxP = jnp.zeros((padded, padded), bool).at[:length, :length].set(jnp.asarray(mask_LxL, bool))
  bias_PxP = jnp.where(mask_PxP, 0.0, MASKED).astype(jnp.float32)
  if knobs["layout"] == "stack":
    out = _stack(pack(params, _depth(params), dtype), x_BxPxD, bias_PxP, num_heads, dtype, knobs, extra)
  else:
    out = _layers(params, x_BxPxD, bias_PxP, num_heads, dtype, knobs, extra)
  return out[:, :length]


def _stack(packed, x_BxPxD, bias_PxP, num_heads, dtype, knobs, extra):
  """One program per sequence walks every block."""
  batch, padded, width = x_BxPxD.shape
  weights = [packed[name] for name in WEIGHTS]
  whole = lambda a: pl.BlockSpec(a.shape, lambda b, n=a.ndim: (0,) * n)  # noqa: E731
  seq = pl.BlockSpec((None, padded, width), lambda b: (b, 0, 0))
  chunk = min(knobs["mlp_chunk"], packed["w1"].shape[-1])
  kernel = functools.partial(_kernel, depth=packed["wq"].shape[0], num_heads=num_heads, dtype=dtype,
                             chunk=chunk)
  return pl.pallas_call(
      kernel, grid=(batch,), in_specs=[seq, whole(bias_PxP)] + [whole(a) for a in weights], out_specs=seq,
      out_shape=jax.ShapeDtypeStruct(x_BxPxD.shape, dtype), **extra,
  )(x_BxPxD, bias_PxP, *weights)


# The layers layout: per block four launches, each a grid of (sequence, part) programs that write disjoint
# outputs (no partial sums, so the result does not depend on the order programs run in):
#   _attention_kernel  (B, heads):     LayerNorm, this head's q / k / v, masked softmax attention -> o
#   _out_proj_kernel   (B, D / cols):  x[:, cols] + sum over heads of o_h @ wo_h[:, cols] + bo
#   _mlp_up_kernel     (B, M / chunk): gelu(LayerNorm(x) @ w1[:, chunk] + b1) -> a
#   _mlp_down_kernel   (B, D / cols):  x[:, cols] + a @ w2[:, cols] + b2 (a loop over M / chunk)
# A LayerNorm needs whole rows, so the block cannot be split into fewer launches without one program
# reading a whole weight matrix; the final LayerNorm is XLA's.

def _f32(ref):
  return ref[...].astype(jnp.float32)


def _attention_kernel(x_ref, bias_ref, ln_s, ln_b, wq, bq, wk, bk, wv, bv, o_ref, *, dtype, scale):
  h = _layer_norm(x_ref[...], _f32(ln_s), _f32(ln_b)).astype(dtype)
  q = plgpu.dot(h, wq[...].astype(dtype)) + _f32(bq)[None, :]
  k = plgpu.dot(h, wk[...].astype(dtype)) + _f32(bk)[None, :]
  v = plgpu.dot(h, wv[...].astype(dtype)) + _f32(bv)[None, :]
  s = plgpu.dot((q * scale).astype(dtype), k.astype(dtype), trans_b=True) + bias_ref[...]
  p = jnp.exp(s - jnp.max(s, axis=-1, keepdims=True))
  p = p / jnp.sum(p, axis=-1, keepdims=True)
  o_ref[...] = plgpu.dot(p.astype(dtype), v.astype(dtype)).astype(o_ref.dtype)


def _out_proj_kernel(x_ref, o_ref, wo, bo, out_ref, *, num_heads, dtype):
  acc = x_ref[...] + _f32(bo)[None, :]
  for hd in range(num_heads):
    acc += plgpu.dot(o_ref[hd], wo[hd].astype(dtype))
  out_ref[...] = acc


def _mlp_up_kernel(x_ref, ln_s, ln_b, w1, b1, a_ref, *, dtype):
  h = _layer_norm(x_ref[...], _f32(ln_s), _f32(ln_b)).astype(dtype)
  a_ref[...] = _gelu(plgpu.dot(h, w1[...].astype(dtype)) + _f32(b1)[None, :]).astype(a_ref.dtype)


def _mlp_down_kernel(x_ref, a_ref, w2, b2, out_ref, *, chunk, dtype):
  # the hidden dimension as a loop of chunks: small tiles, and Triton pipelines the next one's load
  def step(c, acc):
    rows = pl.ds(c * chunk, chunk)
    return acc + plgpu.dot(a_ref[:, rows], w2[rows, :].astype(dtype))

  acc = lax.fori_loop(0, a_ref.shape[-1] // chunk, step, x_ref[...] + _f32(b2)[None, :])
  out_ref[...] = acc


def _layers(params, x_BxPxD, bias_PxP, num_heads, dtype, knobs, extra):
  """flax's own arrays go to the kernels as they are (no restacking or casts in the graph: the kernels
  cast on load), so weights passed as call arguments cost no copies."""
  batch, padded, width = x_BxPxD.shape
  hidden = params["block0"]["fc1"]["kernel"].shape[-1]
  head_dim = width // num_heads
  cols, chunk = min(knobs["cols"], width), min(knobs["mlp_chunk"], hidden)
  f32 = jnp.float32
  whole_vec = pl.BlockSpec((width,), lambda b, j: (0,))
  part = lambda n: pl.BlockSpec((n,), lambda b, j: (j,))  # noqa: E731  a vector's j-th block of n
  seq = pl.BlockSpec((None, padded, width), lambda b, j: (b, 0, 0))
  seq_cols = pl.BlockSpec((None, padded, cols), lambda b, j: (b, 0, j))
  head_w = pl.BlockSpec((width, None, head_dim), lambda b, hd: (0, hd, 0))  # flax's (D, H, dh) kernels
  head_b = pl.BlockSpec((None, head_dim), lambda b, hd: (hd, 0))
  x = x_BxPxD.astype(f32)
  for i in range(_depth(params)):
    blk = params[f"block{i}"]
    attn = blk["attn"]
    o_BxHxPxd = pl.pallas_call(
        functools.partial(_attention_kernel, dtype=dtype, scale=1.0 / np.sqrt(head_dim)),
        grid=(batch, num_heads),
        in_specs=[seq, pl.BlockSpec((padded, padded), lambda b, hd: (0, 0)), whole_vec, whole_vec,
                  head_w, head_b, head_w, head_b, head_w, head_b],
        out_specs=pl.BlockSpec((None, None, padded, head_dim), lambda b, hd: (b, hd, 0, 0)),
        out_shape=jax.ShapeDtypeStruct((batch, num_heads, padded, head_dim), dtype), **extra,
    )(x, bias_PxP, blk["ln_attn"]["scale"], blk["ln_attn"]["bias"],
      *(attn[n][leaf] for n in ("query", "key", "value") for leaf in ("kernel", "bias")))
    x = pl.pallas_call(
        functools.partial(_out_proj_kernel, num_heads=num_heads, dtype=dtype), grid=(batch, width // cols),
        in_specs=[seq_cols, pl.BlockSpec((None, num_heads, padded, head_dim), lambda b, j: (b, 0, 0, 0)),
                  pl.BlockSpec((num_heads, head_dim, cols), lambda b, j: (0, 0, j)), part(cols)],
        out_specs=seq_cols, out_shape=jax.ShapeDtypeStruct(x.shape, f32), **extra,
    )(x, o_BxHxPxd, attn["out"]["kernel"], attn["out"]["bias"])
    a_BxPxM = pl.pallas_call(
        functools.partial(_mlp_up_kernel, dtype=dtype), grid=(batch, hidden // chunk),
        in_specs=[seq, whole_vec, whole_vec, pl.BlockSpec((width, chunk), lambda b, j: (0, j)), part(chunk)],
        out_specs=pl.BlockSpec((None, padded, chunk), lambda b, j: (b, 0, j)),
        out_shape=jax.ShapeDtypeStruct((batch, padded, hidden), dtype), **extra,
    )(x, blk["ln_mlp"]["scale"], blk["ln_mlp"]["bias"], blk["fc1"]["kernel"], blk["fc1"]["bias"])
    x = pl.pallas_call(
        functools.partial(_mlp_down_kernel, chunk=chunk, dtype=dtype), grid=(batch, width // cols),
        in_specs=[seq_cols, pl.BlockSpec((None, padded, hidden), lambda b, j: (b, 0, 0)),
                  pl.BlockSpec((hidden, cols), lambda b, j: (0, j)), part(cols)],
        out_specs=seq_cols, out_shape=jax.ShapeDtypeStruct(x.shape, f32), **extra,
    )(x, a_BxPxM, blk["fc2"]["kernel"], blk["fc2"]["bias"])
  lnf = params["ln_out"]
  return _layer_norm(x, lnf["scale"].astype(f32), lnf["bias"].astype(f32)).astype(dtype)
