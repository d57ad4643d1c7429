"""Diffusion Policy's train/validation episode split, reproduced exactly.

``get_val_mask`` and ``downsample_mask`` follow diffusion_policy/common/sampler.py (both draw from
``np.random.default_rng(seed)``), so a config with the same seed picks the same episodes. Diffusion
Policy's datasets apply the validation mask over all episodes first, then downsample what is left to
``max_train_episodes``; their validation dataset is then every episode not trained on
(``~train_mask``), which with downsampling is far more than the ``val_ratio`` hold-out.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def get_val_mask(n_episodes: int, val_ratio: float, seed: int = 0) -> np.ndarray:
  val_mask = np.zeros(n_episodes, dtype=bool)
  if val_ratio <= 0:
    return val_mask
  # At least one episode for validation and at least one for training, as in Diffusion Policy.
  n_val = min(max(1, round(n_episodes * val_ratio)), n_episodes - 1)
  rng = np.random.default_rng(seed=seed)
  val_mask[rng.choice(n_episodes, size=n_val, replace=False)] = True
  return val_mask


def downsample_mask(mask: np.ndarray, max_n: int | None, seed: int = 0) -> np.ndarray:
  train_mask = np.asarray(mask, bool)
  if max_n is not None and np.sum(train_mask) > max_n:
    current = np.nonzero(train_mask)[0]
    rng = np.random.default_rng(seed=seed)
    keep = current[rng.choice(len(current), size=int(max_n), replace=False)]
    train_mask = np.zeros_like(train_mask)
    train_mask[keep] = True
  return train_mask


@dataclasses.dataclass(frozen=True)
class Split:
  train: np.ndarray  # (E,) bool, episodes trained on
  val: np.ndarray  # (E,) bool, episodes validated on (see split())
  held_out: np.ndarray  # (E,) bool, get_val_mask's episodes (never trained on)


def split(n_episodes: int, val_ratio: float, max_train_episodes: int | None, seed: int,
          val_set: str = "complement") -> Split:
  """Train/val masks the way Diffusion Policy's datasets build them.

  max_train_episodes: None or 0 means no downsampling.
  val_set: "complement" (Diffusion Policy: every episode not trained on) or "held_out" (only
    get_val_mask's episodes).
  """
  if val_set not in ("complement", "held_out"):
    raise ValueError(f"val_set must be 'complement' or 'held_out', got {val_set!r}")
  held_out = get_val_mask(n_episodes, val_ratio, seed)
  train = downsample_mask(~held_out, max_train_episodes or None, seed)
  val = ~train if val_set == "complement" else held_out
  return Split(train=train, val=val, held_out=held_out)
