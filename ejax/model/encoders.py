"""Observation encoders: one token per observation step."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn


class LowDimEncoder(nn.Module):
  """(B, To, O) -> (B, To, D): an MLP applied to each step (a single Linear when ``hidden`` is empty,
  as DP-T's observation embedding)."""
  width: int
  hidden: Sequence[int] = ()

  @nn.compact
  def __call__(self, obs_BxTxO):
    x = obs_BxTxO
    for i, h in enumerate(self.hidden):
      x = nn.gelu(nn.Dense(h, name=f"hidden{i}")(x))
    return nn.Dense(self.width, name="proj")(x)
