"""Per-dimension min-max normalisation to [-1, 1], as Diffusion Policy's 'limits' mode.

Follows diffusion_policy/model/common/normalizer.py ``_fit`` (mode='limits', output_min=-1,
output_max=1, range_eps=1e-4, fit_offset=True), computed in float32 as it does: a dimension whose
range is below range_eps gets scale 1 and is shifted so its value maps to 0 (the middle of the output
range) instead of being divided by ~0.

Stats are a dict of float32 arrays (scale, offset, min, max); ``normalize``/``unnormalize`` use only
broadcasting arithmetic, so they work on NumPy and JAX arrays (and inside jit). ``to_json``/``from_json``
turn (nested) stats into lists and back, for storing inside checkpoints.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

OUTPUT_MIN, OUTPUT_MAX, RANGE_EPS = -1.0, 1.0, 1e-4
FIELDS = ("scale", "offset", "min", "max")


def fit(x_NxD: np.ndarray, range_eps: float = RANGE_EPS) -> dict[str, np.ndarray]:
  x_NxD = np.asarray(x_NxD, np.float32)
  if x_NxD.ndim != 2 or x_NxD.shape[0] == 0:
    raise ValueError(f"fit() wants a non-empty (N, D) array, got shape {x_NxD.shape}")
  if not np.isfinite(x_NxD).all():
    raise ValueError("fit() got NaN or Inf values")
  lo, hi = x_NxD.min(axis=0), x_NxD.max(axis=0)
  width = np.float32(OUTPUT_MAX - OUTPUT_MIN)
  input_range = hi - lo
  constant = input_range < range_eps
  input_range[constant] = width
  scale = width / input_range
  offset = np.float32(OUTPUT_MIN) - scale * lo
  offset[constant] = np.float32((OUTPUT_MAX + OUTPUT_MIN) / 2) - lo[constant]
  return {"scale": scale.astype(np.float32), "offset": offset.astype(np.float32),
          "min": lo.astype(np.float32), "max": hi.astype(np.float32)}


def normalize(x, stats: Mapping[str, object]):
  """x (..., D) in data units -> (..., D) in [-1, 1] over the fitted range."""
  return x * stats["scale"] + stats["offset"]


def unnormalize(y, stats: Mapping[str, object]):
  """Inverse of normalize: (..., D) normalised -> data units."""
  return (y - stats["offset"]) / stats["scale"]


def to_json(stats: Mapping) -> dict:
  """Nested stats -> nested dict of float lists (json.dumps-able)."""
  return {k: to_json(v) if isinstance(v, Mapping) else np.asarray(v, np.float32).tolist()
          for k, v in stats.items()}


def from_json(obj: Mapping) -> dict:
  """Inverse of to_json: lists back to float32 arrays; leaf dicts must hold all FIELDS."""
  if all(k in obj for k in FIELDS) and not any(isinstance(obj[k], Mapping) for k in FIELDS):
    return {k: np.asarray(obj[k], np.float32) for k in obj}
  return {k: from_json(v) for k, v in obj.items()}
