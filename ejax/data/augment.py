"""Dataset-level augmentations: a transformed copy of every training episode, added before windowing.

``cfg.data.augment`` names them, comma-separated (default "": none). Each maps one episode's raw observations by key and its
actions to the transformed episode's, and must keep the task's physics and success test, so a copy is a
demonstration the env could have produced:

  pusht_mirror   PushT reflected across the goal T's axis (``envs.pusht.mirror``): 90 training episodes
                 become 180. Low-dim keys only.

Validation episodes are never copied: the validation loss stays comparable across runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence

import numpy as np

# name -> "module:function" of (obs dict key -> (n, ...), actions (n, A)) -> (obs dict, actions)
AUGMENTATIONS = {"pusht_mirror": "envs.pusht.mirror:mirror_obs"}


def resolve(name: str) -> Callable:
  if name not in AUGMENTATIONS:
    raise ValueError(f"unknown data.augment {name!r}; known: {', '.join(sorted(AUGMENTATIONS))}")
  module, fn = AUGMENTATIONS[name].split(":")
  return getattr(importlib.import_module(module), fn)


def apply(names: Sequence[str], lengths_E: np.ndarray, obs: dict[str, np.ndarray], act_NxA: np.ndarray,
          train_E: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
  """-> (lengths, obs, actions, copy_of) with one copy of each training episode per name appended after the
  originals; ``copy_of`` (E',) is the original episode index of every episode (itself for originals)."""
  fns = [resolve(n) for n in names]
  lengths_E = np.asarray(lengths_E, np.int64)
  step_train = np.repeat(np.asarray(train_E, bool), lengths_E)
  train_idx = np.nonzero(train_E)[0]
  out_obs = {k: [v] for k, v in obs.items()}
  out_act, out_len, copy_of = [act_NxA], [lengths_E], [np.arange(len(lengths_E))]
  for fn in fns:
    o, a = fn({k: v[step_train] for k, v in obs.items()}, act_NxA[step_train])
    if set(o) != set(obs) or len(a) != step_train.sum():
      raise AssertionError(f"augmentation {fn.__name__} changed the keys or the step count")
    for k in obs:
      out_obs[k].append(np.asarray(o[k], obs[k].dtype))
    out_act.append(np.asarray(a, act_NxA.dtype))
    out_len.append(lengths_E[train_idx])
    copy_of.append(train_idx)
  return (np.concatenate(out_len), {k: np.concatenate(v) for k, v in out_obs.items()},
          np.concatenate(out_act), np.concatenate(copy_of))
