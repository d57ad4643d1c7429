"""Dataset-level augmentations: a transformed copy of every training episode, added before windowing.

``cfg.data.augment`` names them, comma-separated (default "": none). Each maps one episode's raw
observations by key and its actions to the transformed episode's, and must keep the task's physics and
success test, so a copy is a demonstration the env could have produced:

  pusht_mirror   PushT reflected across the goal T's axis (``envs.pusht.mirror``): 90 training episodes
                 become 180; camera frames are mirrored too (``frames``), for image policies.

Validation episodes are never copied: the validation loss stays comparable across runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence

import numpy as np

# name -> "module:function" of
#   obs:    (obs dict key -> (n, ...), actions (n, A)) -> (obs dict, actions)
#   frames: uint8 (n, H, W, C) -> the same episodes' transformed frames (absent: no image policy can use it)
AUGMENTATIONS = {"pusht_mirror": {"obs": "envs.pusht.mirror:mirror_obs",
                                  "frames": "envs.pusht.mirror:mirror_frames"}}


def resolve(name: str, part: str = "obs") -> Callable:
  if name not in AUGMENTATIONS:
    raise ValueError(f"unknown data.augment {name!r}; known: {', '.join(sorted(AUGMENTATIONS))}")
  if part not in AUGMENTATIONS[name]:
    raise ValueError(f"data.augment {name!r} cannot transform {part} (it has {sorted(AUGMENTATIONS[name])})")
  module, fn = AUGMENTATIONS[name][part].split(":")
  return getattr(importlib.import_module(module), fn)


def names(spec) -> tuple[str, ...]:
  """cfg.data.augment ("a,b", "" or absent) -> ("a", "b")."""
  return tuple(n.strip() for n in str(spec or "").split(",") if n.strip())


def frames(names_: Sequence[str], train_frames_NxHxWxC: np.ndarray) -> np.ndarray:
  """The training frames in the row order ``apply`` gives the training steps: originals, then one
  transformed copy per name."""
  fns = [resolve(n, "frames") for n in names_]
  return np.concatenate([train_frames_NxHxWxC] + [np.asarray(fn(train_frames_NxHxWxC), np.uint8)
                                                   for fn in fns])


def apply(names: Sequence[str], lengths_E: np.ndarray, obs: dict[str, np.ndarray], act_NxA: np.ndarray,
          train_E: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
  """-> (lengths, obs, actions, copy_of) with one copy of each training episode per name appended after the
  originals; ``copy_of`` (E',) is the original episode index of every episode (itself for originals)."""
  fns = [resolve(n) for n in names]
  lengths_E = np.asarray(lengths_E, np.int64)
  step_train = np.repeat(np.asarray(train_E, bool), lengths_E)
  train_idx = np.nonzero(train_E)[0]
  train_obs, train_act = {k: v[step_train] for k, v in obs.items()}, act_NxA[step_train]
  out_obs = {k: [v] for k, v in obs.items()}
  out_act, out_len, copy_of = [act_NxA], [lengths_E], [np.arange(len(lengths_E))]
  for fn in fns:
    o, a = fn(train_obs, train_act)
    if set(o) != set(obs) or len(a) != len(train_act):
      raise AssertionError(f"augmentation {fn.__name__} changed the keys or the step count")
    for k in obs:
      out_obs[k].append(np.asarray(o[k], obs[k].dtype))
    out_act.append(np.asarray(a, act_NxA.dtype))
    out_len.append(lengths_E[train_idx])
    copy_of.append(train_idx)
  return (np.concatenate(out_len), {k: np.concatenate(v) for k, v in out_obs.items()},
          np.concatenate(out_act), np.concatenate(copy_of))
