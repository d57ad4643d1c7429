"""Observation encoders: one token per observation step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax.numpy as jnp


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
