"""Decoder-only transformer over [observation tokens ; action tokens].

Pre-LayerNorm blocks (as DP-T and GPT-2). Which token may attend to which is a config choice:

- ``full``: every token sees every token. The chunk is produced in one pass, so there is no
  autoregression to protect; each action token sees the observations and all other action tokens.
- ``causal`` (the experiments' default, with DP-T's dropout and decay: it scored higher on PushT,
  benchmarks/RESULTS.md): token i sees tokens <= i (observations first, then action tokens in time
  order), as DP-T.
- ``prefix``: observation tokens see only observation tokens; action tokens see everything (prefix LM).
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

ATTENTION_PATTERNS = ("full", "causal", "prefix")


def attention_mask(pattern: str, num_obs_tokens: int, num_act_tokens: int) -> np.ndarray:
  """Boolean (L, L) mask, True where query row i may attend to key column j."""
  n = num_obs_tokens + num_act_tokens
  if pattern == "full":
    return np.ones((n, n), bool)
  if pattern == "causal":
    return np.tril(np.ones((n, n), bool))
  if pattern == "prefix":
    mask = np.ones((n, n), bool)
    mask[:num_obs_tokens, num_obs_tokens:] = False
    return mask
  raise ValueError(f"unknown attention pattern {pattern!r}; valid: {ATTENTION_PATTERNS}")


class Block(nn.Module):
  width: int
  num_heads: int
  mlp_ratio: int = 4
  dropout: float = 0.0
  dtype: Any = jnp.float32  # compute dtype; parameters stay float32

  @nn.compact
  def __call__(self, x_BxLxD, mask_LxL, deterministic: bool = True):
    h = nn.LayerNorm(dtype=self.dtype, name="ln_attn")(x_BxLxD)
    h = nn.MultiHeadDotProductAttention(
        num_heads=self.num_heads, qkv_features=self.width, dropout_rate=self.dropout,
        deterministic=deterministic, dtype=self.dtype, name="attn")(h, h, mask=mask_LxL[None, None])
    x_BxLxD = x_BxLxD + nn.Dropout(self.dropout)(h, deterministic=deterministic)
    h = nn.LayerNorm(dtype=self.dtype, name="ln_mlp")(x_BxLxD)
    h = nn.Dense(self.mlp_ratio * self.width, dtype=self.dtype, name="fc1")(h)
    h = nn.gelu(h)
    h = nn.Dense(self.width, dtype=self.dtype, name="fc2")(h)
    return x_BxLxD + nn.Dropout(self.dropout)(h, deterministic=deterministic)


class Transformer(nn.Module):
  depth: int
  width: int
  num_heads: int
  mlp_ratio: int = 4
  dropout: float = 0.0
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x_BxLxD, mask_LxL, deterministic: bool = True):
    mask_LxL = jnp.asarray(mask_LxL)
    for i in range(self.depth):
      x_BxLxD = Block(self.width, self.num_heads, self.mlp_ratio, self.dropout, self.dtype, name=f"block{i}")(
          x_BxLxD, mask_LxL, deterministic)
    return nn.LayerNorm(dtype=self.dtype, name="ln_out")(x_BxLxD)
