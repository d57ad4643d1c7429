"""flax's dropout, its mask recomputed in the backward pass from the key instead of kept.

``flax.linen.Dropout`` draws a Bernoulli mask from its key and applies it; autodiff keeps the mask for the
backward pass. In the PushT train step (H100, bf16, batch 1024) XLA computed the step's 16 residual-dropout
masks, (18432, 256) each, in one fusion (0.29 ms a step) after their random bits (the ``[rng]`` scope,
0.30 ms), and the steps without dropout ran 5% faster (98.5 against 93.7 steps/s; benchmarks/RESULTS.md,
"Short attention on the GPU"). Here the forward and the backward each draw the mask from the key where they
apply it, so nothing but the key is kept between them and each draw can fuse into the kernel that uses it.
The backward's key passes an optimisation barrier, so XLA does not merge the two draws back into one kept
mask. Measured on an H100 it saves ~1% (95.1 against 93.9 steps/s): drawing the bits twice costs about
what keeping the mask did (RESULTS.md, "The mailbox").

The same function as flax's, mask included: the same key (``make_rng("dropout")`` at the same module path:
this class is named ``Dropout`` too, so auto-naming gives it flax's ``Dropout_0``, ``Dropout_1``...), the
same ``jax.random.bernoulli`` draw, the same ``select(mask, x / keep, 0)``, bit for bit.
"""

from __future__ import annotations

import functools

import flax.linen as nn
import jax
import jax.numpy as jnp

IMPLS = ("flax", "recompute")


def _apply(x, key, rate: float):
  keep_prob = 1.0 - rate
  mask = jax.random.bernoulli(key, p=keep_prob, shape=x.shape)
  return jax.lax.select(mask, x / keep_prob, jnp.zeros_like(x))


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def recomputed(x, key, rate: float):
  """``select(bernoulli(key, 1 - rate), x / (1 - rate), 0)``, its mask drawn again for the gradient."""
  return _apply(x, key, rate)


def _recomputed_fwd(x, key, rate):
  return _apply(x, key, rate), key


def _recomputed_bwd(rate, key, g):
  key = jax.lax.optimization_barrier(key)  # a draw of its own, not the forward's kept
  return _apply(g, key, rate), None


recomputed.defvjp(_recomputed_fwd, _recomputed_bwd)


class Dropout(nn.Module):
  """``nn.Dropout(rate)`` with ``impl``: ``flax`` (flax's own) or ``recompute`` (the mask drawn again in the
  backward pass; the same outputs and gradients)."""
  rate: float
  impl: str = "flax"

  @nn.compact
  def __call__(self, x, deterministic: bool):
    if self.impl not in IMPLS:
      raise ValueError(f"unknown dropout impl {self.impl!r}; valid: {IMPLS}")
    if self.rate == 0.0 or deterministic:
      return x
    if self.rate == 1.0:
      return jnp.zeros_like(x)
    key = self.make_rng("dropout")
    if self.impl == "flax":
      return _apply(x, key, self.rate)
    return recomputed(x, key, self.rate)
