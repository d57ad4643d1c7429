"""A dataset of demonstration episodes as plain NumPy arrays, and the checks every reader applies.

Layout: all episodes concatenated along the first axis, one array per key, plus ``episode_ends``
(exclusive end index of each episode), as in Diffusion Policy's replay buffer. Flat arrays make the
global step indices of the window table (sequence.py) direct offsets, and slicing an episode is a
view, not a copy. ``episode(i)`` gives the per-episode dict view when code wants one.

Validation happens here once, for every reader, so "nothing is trained on partial data" holds no
matter where the data came from.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from ejax.data import errors


@dataclasses.dataclass(frozen=True)
class Dataset:
  data: dict[str, np.ndarray]  # key -> (N, ...) all episodes concatenated
  episode_ends: np.ndarray  # (E,) int64, exclusive end of each episode; last == N
  source: str  # file the data came from, for messages and run info
  episode_names: tuple[str, ...] = ()  # e.g. demo_7; empty means "episode <index>"
  meta: dict = dataclasses.field(default_factory=dict)  # reader extras, e.g. env_args

  @property
  def num_episodes(self) -> int:
    return int(len(self.episode_ends))

  @property
  def num_steps(self) -> int:
    return int(self.episode_ends[-1]) if len(self.episode_ends) else 0

  @property
  def episode_starts(self) -> np.ndarray:
    return np.concatenate([[0], self.episode_ends[:-1]]).astype(np.int64)

  @property
  def lengths(self) -> np.ndarray:
    return np.diff(np.concatenate([[0], self.episode_ends])).astype(np.int64)

  def label(self, i: int) -> str:
    return f"{self.episode_names[i]} (#{i})" if self.episode_names else str(i)

  def episode(self, i: int) -> dict[str, np.ndarray]:
    start, end = int(self.episode_starts[i]), int(self.episode_ends[i])
    return {k: v[start:end] for k, v in self.data.items()}

  def subset(self, mask_E: np.ndarray) -> Dataset:
    """The episodes where ``mask_E`` is true, renumbered from 0 (copies the selected steps)."""
    mask_E = np.asarray(mask_E, bool)
    if mask_E.shape != (self.num_episodes,):
      raise ValueError(f"episode mask has shape {mask_E.shape}, expected ({self.num_episodes},)")
    step_mask = np.repeat(mask_E, self.lengths)
    names = tuple(n for n, keep in zip(self.episode_names, mask_E, strict=True) if keep)
    return Dataset(
        data={k: v[step_mask] for k, v in self.data.items()},
        episode_ends=np.cumsum(self.lengths[mask_E]).astype(np.int64),
        source=self.source,
        episode_names=names,
        meta=dict(self.meta),
    )


def check_episode_ends(path: object, ends: np.ndarray, key: str = "meta/episode_ends") -> np.ndarray:
  """episode_ends must be 1-D integers, start above 0 and strictly increase (no empty episode)."""
  ends = np.asarray(ends)
  if ends.ndim != 1 or ends.size == 0:
    raise errors.DataError(path, f"expected a non-empty 1-D array of episode ends, got shape {ends.shape}",
                           key=key)
  if not np.issubdtype(ends.dtype, np.integer):
    raise errors.DataError(path, f"expected integer episode ends, got dtype {ends.dtype}", key=key)
  lengths = np.diff(np.concatenate([[0], ends]))
  bad = np.nonzero(lengths <= 0)[0]
  if bad.size:
    i = int(bad[0])
    prev = int(ends[i - 1]) if i else 0
    raise errors.DataError(
        path, f"episode ends must strictly increase from 0 (no empty episodes); end {int(ends[i])} follows "
        f"{prev}, so the episode has {int(lengths[i])} steps", episode=i, key=key)
  return ends.astype(np.int64)


def validate(ds: Dataset) -> Dataset:
  """Check a flat dataset: ends consistent with every array, numeric arrays finite. Returns ds."""
  ends = check_episode_ends(ds.source, ds.episode_ends)
  if not ds.data:
    raise errors.DataError(ds.source, "expected at least one data array, got none")
  if ds.episode_names and len(ds.episode_names) != len(ends):
    raise ValueError(f"{len(ds.episode_names)} episode names for {len(ends)} episodes")
  n = int(ends[-1])
  for key, arr in ds.data.items():
    if arr.ndim < 1 or len(arr) != n:
      raise errors.DataError(ds.source, f"expected {n} steps (the last episode end), got shape {arr.shape}",
                             key=key)
    check_finite(ds, key, arr)
  return ds


def check_finite(ds: Dataset, key: str, arr: np.ndarray) -> None:
  """Raise on the first NaN/Inf of a float array, naming the episode it falls in."""
  if not np.issubdtype(arr.dtype, np.floating):
    return
  finite_N = np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
  if finite_N.all():
    return
  step = int(np.argmin(finite_N))
  ep = int(np.searchsorted(ds.episode_ends, step, side="right"))
  value = arr.reshape(len(arr), -1)[step][~np.isfinite(arr.reshape(len(arr), -1)[step])][0]
  start = int(ds.episode_starts[ep])
  raise errors.DataError(ds.source, f"expected finite values, found {value} at step {step - start} of the "
                         f"episode (global step {step})", episode=ds.label(ep), key=key)


def from_episodes(episodes: Sequence[Mapping[str, np.ndarray]], source: str, *,
                  names: Sequence[str] = (), meta: dict | None = None) -> Dataset:
  """Concatenate per-episode dicts after checking each: same keys, equal lengths, >0 steps."""
  names = tuple(names)
  label = lambda i: f"{names[i]} (#{i})" if names else str(i)
  if not episodes:
    raise errors.DataError(source, "expected at least one episode, got none")
  keys = list(episodes[0].keys())
  lengths = []
  for i, ep in enumerate(episodes):
    if sorted(ep.keys()) != sorted(keys):
      raise errors.DataError(source, f"expected keys {sorted(keys)} like episode {label(0)}, got "
                             f"{sorted(ep.keys())}", episode=label(i))
    n = {k: len(np.asarray(v)) if np.ndim(v) else -1 for k, v in ep.items()}
    first = keys[0]
    for k in keys:
      if n[k] != n[first]:
        raise errors.DataError(source, f"expected {n[first]} steps like key '{first}', got {n[k]}",
                               episode=label(i), key=k)
    if n[first] <= 0:
      raise errors.DataError(source, "expected a non-empty episode, got 0 steps", episode=label(i), key=first)
    lengths.append(n[first])
  data = {}
  for k in keys:
    shapes = {np.shape(ep[k])[1:] for ep in episodes}
    if len(shapes) > 1:
      raise errors.DataError(source, f"expected one per-step shape across episodes, got {sorted(shapes)}",
                             key=k)
    data[k] = np.concatenate([np.asarray(ep[k]) for ep in episodes], axis=0)
  ds = Dataset(data=data, episode_ends=np.cumsum(lengths).astype(np.int64), source=str(source),
               episode_names=names, meta=dict(meta or {}))
  return validate(ds)
