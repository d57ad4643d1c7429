"""short_attention: flax's attention as one Pallas kernel forward and one backward (Pallas's interpreter on
the CPU), the same function and gradient as flax's, dropout included, and a model that trains the same."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax.model import short_attention, transformer


def _qkv(batch=3, length=18, heads=2, head_dim=16, seed=0):
  keys = jax.random.split(jax.random.key(seed), 3)
  return tuple(jax.random.normal(k, (batch, length, heads, head_dim)) for k in keys)


@pytest.mark.parametrize("deterministic", [True, False])
def test_the_same_function_and_gradient_as_flax_dropout_included(deterministic):
  q, k, v = _qkv()
  mask = jnp.asarray(transformer.attention_mask("dpt", 2, 16))[None, None]
  args = dict(mask=mask, dropout_rng=jax.random.key(7), dropout_rate=0.25, deterministic=deterministic)

  def loss(fn):
    return lambda q, k, v: jnp.sum(jnp.sin(fn(q, k, v, **args)))

  np.testing.assert_allclose(short_attention.attention(q, k, v, **args),
                             nn.dot_product_attention(q, k, v, **args), atol=2e-6)
  got = jax.grad(loss(short_attention.attention), argnums=(0, 1, 2))(q, k, v)
  want = jax.grad(loss(nn.dot_product_attention), argnums=(0, 1, 2))(q, k, v)
  for g, w in zip(got, want):
    assert float(jnp.abs(w).max()) > 0.1  # the masked, dropped weights still pass gradient
    np.testing.assert_allclose(g, w, atol=2e-6)


def test_dropout_draws_flax_mask():
  # with dropout on, a different key gives a different output, and the same key flax's output
  q, k, v = _qkv(batch=2)
  a, b = (short_attention.attention(q, k, v, dropout_rng=jax.random.key(s), dropout_rate=0.5) for s in (1, 2))
  assert float(jnp.abs(a - b).max()) > 0.1
  np.testing.assert_allclose(a, nn.dot_product_attention(q, k, v, dropout_rng=jax.random.key(1),
                                                         dropout_rate=0.5), atol=2e-6)


def test_bfloat16_near_the_float32_reference():
  q, k, v = _qkv()
  mask = jnp.asarray(transformer.attention_mask("causal", 2, 16))
  out = short_attention.attention(q, k, v, mask=mask[None, None], dtype=jnp.bfloat16, deterministic=True)
  assert out.dtype == jnp.bfloat16
  want = short_attention.reference(q, k, v, mask, jnp.ones((18, 18)), jnp.float32)
  np.testing.assert_allclose(out.astype(jnp.float32), want, atol=0.05)


def test_a_transformer_trains_the_same_under_short_and_flax():
  x = jax.random.normal(jax.random.key(3), (2, 6, 32))
  mask = transformer.attention_mask("causal", 2, 4)

  def make(impl):
    return transformer.Transformer(depth=2, width=32, num_heads=2, dropout=0.1, attention_impl=impl,
                                   residual_layout="rows")

  params = make("flax").init(jax.random.key(0), x, mask)["params"]

  def loss(impl):
    def fn(p):
      out = make(impl).apply({"params": p}, x, mask, deterministic=False, rngs={"dropout": jax.random.key(5)})
      return jnp.mean(out ** 2)
    return jax.value_and_grad(fn)(params)

  (l_short, g_short), (l_flax, g_flax) = loss("short"), loss("flax")
  np.testing.assert_allclose(l_short, l_flax, rtol=1e-6)
  for a, b in zip(jax.tree.leaves(g_short), jax.tree.leaves(g_flax)):
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_per_sequence_masks_take_flax_path_and_the_kernel_says_why():
  q, k, v = _qkv(batch=2)
  mask = jax.random.bernoulli(jax.random.key(4), 0.7, (2, 1, 18, 18)) | jnp.eye(18, dtype=bool)
  fn = transformer.attention_fn("short", "dpt")
  np.testing.assert_allclose(fn(q, k, v, mask=mask, deterministic=True),
                             nn.dot_product_attention(q, k, v, mask=mask, deterministic=True), atol=1e-6)
  with pytest.raises(ValueError, match="one \\(L, L\\) mask"):
    short_attention.attention(q, k, v, mask=mask, deterministic=True)


def test_a_head_size_triton_cannot_tile_is_refused():
  q, k, v = _qkv(head_dim=24)
  with pytest.raises(ValueError, match="power-of-two head size"):
    short_attention.attention(q, k, v, deterministic=True)
