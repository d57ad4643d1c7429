"""Observation specs: which recorded keys (and which of their features) form the policy's input vector.

A spec is "name" or "name[a:b]"; e.g. ``("keypoint", "state[0:2]")`` for PushT gives 20 numbers: the
9 keypoints flattened in memory order (x0, y0, x1, y1, ...) then the agent's x, y, which is Diffusion
Policy's low-dim observation.

A spec may wrap that in a feature transform, "fn(name)" or "fn(name[a:b])". One so far:

  ``rot6d``  a 4-wide (x, y, z, w) unit quaternion (robomimic's and robosuite's order) -> the first two rows
             of its rotation matrix, 6 numbers (``envs.robomimic.osc.mat_to_rot6d``'s convention). q and -q
             are one rotation, and robosuite's quaternions are made unique by w >= 0, which flips a
             quaternion's sign whenever w crosses 0: for a gripper pointing down and an upright object, w
             is near 0 all the time (``benchmarks/quat_sign.py``). An object's own quaternion is MuJoCo's
             free-joint state, continuous in time, but a yaw drawn from [0, 2 pi) starts it at w = cos(yaw /
             2): nuts at 1 and 359 degrees start at w = +1 and -1. The matrix is the same for q and -q and
             continuous in the rotation (Zhou et al. 2019, "On the continuity of rotation representations").
             Measured on Square (``benchmarks/RESULTS.md``, "Quaternion observations"): the raw quaternions
             scored higher (delta, noise 0: 0.935 against 0.884 on 1,000 episodes, one seed each, inside the
             0.68-0.92 spread of four seeds of the raw policy), so the robomimic experiments read them raw;
             the policies had learned the flips.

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
_FN_RE = re.compile(r"^\s*([a-z0-9_]+)\s*\((.*)\)\s*$")


def _rot6d_from_quat_xyzw(q):
  """(..., 4) x, y, z, w -> (..., 6): ``envs.robomimic.osc``'s quaternion -> matrix -> 6-D rotation, the
  convention of the absolute actions (``ejax.data.abs_actions``); NumPy in gives NumPy out."""
  import jax

  from envs.robomimic import osc  # here: importing ejax.data does not load the MuJoCo tasks
  q_Nx4 = jnp.reshape(jnp.asarray(q), (-1, 4))
  r6_Nx6 = jax.vmap(lambda q_4: osc.mat_to_rot6d(osc.quat_wxyz_to_mat(jnp.concatenate([q_4[3:], q_4[:3]]))))(
      q_Nx4)
  out = jnp.reshape(r6_Nx6, tuple(np.shape(q)[:-1]) + (6,))
  return np.asarray(out) if isinstance(q, np.ndarray) else out


# name -> (input width, output width, fn(x (..., in)) -> (..., out), NumPy in gives NumPy out)
TRANSFORMS = {"rot6d": (4, 6, _rot6d_from_quat_xyzw)}


@dataclasses.dataclass(frozen=True)
class Spec:
  name: str
  start: int | None = None
  stop: int | None = None
  transform: str | None = None

  @property
  def feature_slice(self) -> slice:
    return slice(self.start, self.stop)

  def __str__(self) -> str:
    if self.start is None and self.stop is None:
      inner = self.name
    else:
      a, b = ("" if x is None else x for x in (self.start, self.stop))
      inner = f"{self.name}[{a}:{b}]"
    return f"{self.transform}({inner})" if self.transform else inner


def parse(spec: str | Spec) -> Spec:
  if isinstance(spec, Spec):
    return spec
  transform, inner = None, spec
  f = _FN_RE.match(spec)
  if f:
    transform, inner = f.groups()
    if transform not in TRANSFORMS:
      raise ValueError(f"observation spec {spec!r}: unknown transform {transform!r}; "
                       f"have {sorted(TRANSFORMS)}")
  m = _SPEC_RE.match(inner)
  if not m:
    raise ValueError(f"observation spec {spec!r} is not 'name', 'name[a:b]' or 'fn(name[a:b])'")
  name, a, b = m.groups()
  return Spec(name, int(a) if a else None, int(b) if b else None, transform)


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
    if s.transform:
      n_in, n_out, _ = TRANSFORMS[s.transform]
      if n != n_in:
        raise ValueError(f"spec '{s}': {s.transform} takes {n_in} features, the slice selects {n} of "
                         f"'{s.name}' (per-step shape {tuple(feature_shapes[s.name])})")
      n = n_out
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
    part = x.reshape(b + (-1,))[..., s.feature_slice]
    if s.transform:
      part = TRANSFORMS[s.transform][2](part)
    parts.append(part)
  if all(isinstance(p, np.ndarray) for p in parts):
    return np.concatenate(parts, axis=-1)
  return jnp.concatenate([jnp.asarray(p) for p in parts], axis=-1)
