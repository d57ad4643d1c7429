"""Observation specs: which recorded keys (and which of their features) form the policy's input vector.

A spec is "name" or "name[a:b]"; e.g. ``("keypoint", "state[0:2]")`` for PushT gives 20 numbers: the
9 keypoints flattened in memory order (x0, y0, x1, y1, ...) then the agent's x, y, which is Diffusion
Policy's low-dim observation.

Design: the caller says how many leading axes are batch axes (``batch_ndim``); everything after them is
one step's features, flattened in C order, and the slice applies to that flat feature axis. So the same
specs serve the dataset (arrays (T, ...), batch_ndim=1) and a batched env (obs["keypoint"] (B, 9, 2),
batch_ndim=1; or a history (B, To, 9, 2), batch_ndim=2). NumPy in gives NumPy out, JAX in gives JAX out.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence

import jax.numpy as jnp
import numpy as np

_SPEC_RE = re.compile(r"^\s*([A-Za-z0-9_./-]+)\s*(?:\[\s*(-?\d*)\s*:\s*(-?\d*)\s*\])?\s*$")


@dataclasses.dataclass(frozen=True)
class Spec:
  name: str
  start: int | None = None
  stop: int | None = None

  @property
  def feature_slice(self) -> slice:
    return slice(self.start, self.stop)

  def __str__(self) -> str:
    if self.start is None and self.stop is None:
      return self.name
    return f"{self.name}[{'' if self.start is None else self.start}:{'' if self.stop is None else self.stop}]"


def parse(spec: str | Spec) -> Spec:
  if isinstance(spec, Spec):
    return spec
  m = _SPEC_RE.match(spec)
  if not m:
    raise ValueError(f"observation spec {spec!r} is not 'name' or 'name[a:b]'")
  name, a, b = m.groups()
  return Spec(name, int(a) if a else None, int(b) if b else None)


def parse_all(specs: Sequence[str | Spec]) -> tuple[Spec, ...]:
  if isinstance(specs, str):  # a bare string would be parsed character by character
    specs = (specs,)
  out = tuple(parse(s) for s in specs)
  if not out:
    raise ValueError("need at least one observation spec")
  return out


def names(specs: Sequence[str | Spec]) -> list[str]:
  """Distinct keys the specs read, in first-use order (what a reader must load)."""
  return list(dict.fromkeys(s.name for s in parse_all(specs)))


def dims(specs: Sequence[str | Spec], feature_shapes: Mapping[str, tuple[int, ...]]) -> list[int]:
  """Width each spec contributes, given each key's per-step shape (e.g. {"keypoint": (9, 2)})."""
  out = []
  for s in parse_all(specs):
    if s.name not in feature_shapes:
      raise KeyError(f"observation key '{s.name}' not available; have {sorted(feature_shapes)}")
    width = int(np.prod(feature_shapes[s.name], dtype=np.int64))
    n = len(range(width)[s.feature_slice])
    if n == 0:
      raise ValueError(f"spec '{s}' selects no features from '{s.name}' of per-step shape "
                       f"{tuple(feature_shapes[s.name])}")
    out.append(n)
  return out


def select(obs: Mapping[str, object], specs: Sequence[str | Spec], batch_ndim: int = 1):
  """Concatenate the specs' features: each obs[name] (*batch, *feature) -> (*batch, O)."""
  parsed = parse_all(specs)
  shapes = {}
  for s in parsed:
    if s.name not in obs:
      raise KeyError(f"observation key '{s.name}' not available; have {sorted(obs)}")
    shapes[s.name] = tuple(np.shape(obs[s.name])[batch_ndim:])
  dims(parsed, shapes)  # raises on empty selections before any work
  parts = []
  batch = None
  for s in parsed:
    x = obs[s.name]
    if np.ndim(x) < batch_ndim:
      raise ValueError(f"'{s.name}' has shape {np.shape(x)}, fewer than batch_ndim={batch_ndim} axes")
    b = tuple(np.shape(x)[:batch_ndim])
    if batch is not None and b != batch:
      raise ValueError(f"'{s.name}' has batch shape {b}, other keys have {batch}")
    batch = b
    parts.append(x.reshape(b + (-1,))[..., s.feature_slice])
  if all(isinstance(p, np.ndarray) for p in parts):
    return np.concatenate(parts, axis=-1)
  return jnp.concatenate([jnp.asarray(p) for p in parts], axis=-1)
