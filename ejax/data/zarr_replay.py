"""Reader for Diffusion Policy's replay buffer: a zarr group with ``data/<key>`` and ``meta/episode_ends``.

The caller names the keys it wants, so low-dim training never touches the 2.8 GB ``img`` array. Image
arrays can be converted to uint8 as they are read, one chunk range at a time, so the float32 copy never
exists in full. ``episodes`` restricts the read to some episodes (a test reads images of a few).

Zarr returns the fill value for chunk files that are missing, so a truncated copy of a store would read
as zeros without complaint; the reader counts stored chunks and refuses a store with holes unless told
the holes are intended (``allow_missing_chunks``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import numpy as np
import zarr

from ejax.data import episodes as episodes_lib
from ejax.data import errors

_ENDS_KEY = "meta/episode_ends"


def _open(path: str) -> zarr.Group:
  if not os.path.exists(path):
    raise errors.DataError(path, "expected a zarr replay buffer (directory store); the path does not exist")
  try:
    root = zarr.open_group(path, mode="r")
  except Exception as e:  # zarr raises several types for a non-store path; all mean the same here
    raise errors.DataError(path, f"expected a zarr group, could not open it ({type(e).__name__}: {e})") from e
  for group in ("data", "meta"):
    if group not in root or not isinstance(root[group], zarr.Group):
      raise errors.DataError(path, f"expected a '{group}' group (Diffusion Policy replay buffer layout), "
                             f"found {sorted(root.keys())}")
  return root


def list_keys(path: str | os.PathLike) -> list[str]:
  """Names of the arrays under ``data/``."""
  return sorted(_open(str(path))["data"].array_keys())


def _array(root: zarr.Group, path: str, key: str, allow_missing_chunks: bool) -> zarr.Array:
  data = root["data"]
  if key not in data or not isinstance(data[key], zarr.Array):
    raise errors.DataError(path, f"requested key not found; data/ holds {sorted(data.array_keys())}",
                           key=f"data/{key}")
  arr = data[key]
  if not allow_missing_chunks and arr.nchunks_initialized != arr.nchunks:
    raise errors.DataError(path, f"expected {arr.nchunks} stored chunks, found {arr.nchunks_initialized}: "
                           "the store looks truncated (zarr would fill the holes with "
                           f"{arr.fill_value!r}); if it was written with write_empty_chunks=False, pass "
                           "allow_missing_chunks=True", key=f"data/{key}")
  return arr


def _read_ends(root: zarr.Group, path: str) -> np.ndarray:
  if "episode_ends" not in root["meta"]:
    raise errors.DataError(path, f"expected meta/episode_ends, meta/ holds {sorted(root['meta'].keys())}",
                           key=_ENDS_KEY)
  try:
    ends = root[_ENDS_KEY][:]
  except Exception as e:
    raise errors.DataError(path, f"could not decode the array ({type(e).__name__}: {e})",
                           key=_ENDS_KEY) from e
  return episodes_lib.check_episode_ends(path, ends, key=_ENDS_KEY)


def _ranges(ends: np.ndarray, episode_ids: np.ndarray) -> list[tuple[int, int]]:
  """Merged contiguous step ranges covering the chosen episodes (so a slice of episodes is one read)."""
  starts = np.concatenate([[0], ends[:-1]])
  out: list[tuple[int, int]] = []
  for e in episode_ids:
    s, t = int(starts[e]), int(ends[e])
    if out and out[-1][1] == s:
      out[-1] = (out[-1][0], t)
    else:
      out.append((s, t))
  return out


def _read_key(arr: zarr.Array, path: str, key: str, ranges: list[tuple[int, int]], as_uint8: bool,
              ds_for_msgs: episodes_lib.Dataset) -> np.ndarray:
  n = sum(t - s for s, t in ranges)
  out = np.empty((n,) + arr.shape[1:], np.uint8 if as_uint8 else arr.dtype)
  # Read uint8 images one chunk-row range at a time: bounded float32 memory.
  step = int(arr.chunks[0]) * 8 if as_uint8 else max(n, 1)
  pos = 0
  for s, t in ranges:
    for a in range(s, t, step):
      b = min(a + step, t)
      try:
        block = arr[a:b]
      except Exception as e:  # blosc/zarr raise RuntimeError/ValueError/OSError for damaged chunks
        raise errors.DataError(path, f"could not decode steps {a}..{b} (corrupt or truncated chunk: "
                               f"{type(e).__name__}: {e})", key=f"data/{key}") from e
      if as_uint8:
        block = _to_uint8(block, path, key, a, ds_for_msgs)
      out[pos:pos + (b - a)] = block
      pos += b - a
  return out


def _to_uint8(block: np.ndarray, path: str, key: str, first_step: int,
              ds: episodes_lib.Dataset) -> np.ndarray:
  if block.dtype == np.uint8:
    return block
  bad = ~np.isfinite(block) | (block < -0.5) | (block > 255.5)
  if bad.any():
    step = first_step + int(np.argmax(bad.reshape(len(block), -1).any(axis=1)))
    ep = int(np.searchsorted(ds.episode_ends, step, side="right"))
    raise errors.DataError(path, f"expected pixel values in 0..255 for uint8 conversion, found "
                           f"{block[bad][0]} at global step {step}", episode=ep, key=f"data/{key}")
  return np.rint(block).astype(np.uint8)


def read(path: str | os.PathLike, keys: Sequence[str], *, uint8_keys: Iterable[str] = (),
         episodes: Sequence[int] | slice | None = None, allow_missing_chunks: bool = False
         ) -> episodes_lib.Dataset:
  """Read ``data/<key>`` for each key and validate everything.

  uint8_keys: keys (e.g. "img") stored as float 0..255 to return as uint8.
  episodes: indices or a slice of episodes to read (default all); the result is renumbered from 0.
  allow_missing_chunks: accept chunk files that are absent (read as the fill value). Diffusion Policy's
    stores hold every chunk; zarr 3 by default skips chunks that are all fill value, so a store written
    that way needs this.
  """
  path = str(path)
  keys = list(keys)
  uint8_keys = set(uint8_keys)
  if not keys:
    raise ValueError("read() needs at least one key")
  if not uint8_keys <= set(keys):
    raise ValueError(f"uint8_keys {sorted(uint8_keys - set(keys))} are not among the requested keys")
  root = _open(path)
  ends = _read_ends(root, path)
  arrays = {k: _array(root, path, k, allow_missing_chunks) for k in keys}
  for k, arr in arrays.items():
    if arr.shape[0] != int(ends[-1]):
      raise errors.DataError(path, f"expected {int(ends[-1])} steps (the last episode end), array has shape "
                             f"{arr.shape}", key=f"data/{k}")
  all_ids = np.arange(len(ends))
  ids = all_ids if episodes is None else np.atleast_1d(all_ids[episodes])
  if ids.size == 0:
    raise errors.DataError(path, f"expected a non-empty episode selection, got {episodes!r}")
  ranges = _ranges(ends, ids)
  lengths = np.diff(np.concatenate([[0], ends]))[ids]
  shell = episodes_lib.Dataset(data={}, episode_ends=ends, source=path)  # for error messages only
  data = {k: _read_key(arrays[k], path, k, ranges, k in uint8_keys, shell) for k in keys}
  # Name a partial read's episodes by their index in the file, so messages point at the right one.
  names = () if episodes is None else tuple(f"episode {i} of the file" for i in ids)
  ds = episodes_lib.Dataset(data=data, episode_ends=np.cumsum(lengths).astype(np.int64), source=path,
                            episode_names=names, meta={"episode_ids": ids})
  return episodes_lib.validate(ds)
