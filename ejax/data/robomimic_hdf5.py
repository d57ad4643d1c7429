"""Robomimic HDF5 demonstrations: reader and atomic writer (layout in shared/specs/robomimic_hdf5.md).

Dataset keys used on the NumPy side (episodes.Dataset.data):
  "actions", "obs/<key>", and when present and asked for "next_obs/<key>", "states", "rewards", "dones".
The namespacing keeps an observation called e.g. "states" apart from the simulator states.

Only the actions and the requested observation keys are required; files in the wild lack states,
env_args, masks or next_obs, and reading must not depend on them.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence

import h5py
import numpy as np
import tqdm

from ejax.data import episodes as episodes_lib
from ejax.data import errors

_DEMO_RE = re.compile(r"^demo_(\d+)$")
OPTIONAL = ("states", "rewards", "dones")


def demo_sort_key(name: str) -> tuple:
  """demo_2 before demo_10; names that do not parse sort after, alphabetically."""
  m = _DEMO_RE.match(name)
  return (0, int(m.group(1)), "") if m else (1, 0, name)


def _open(path: str) -> h5py.File:
  if not os.path.exists(path):
    raise errors.DataError(path, "expected a Robomimic HDF5 file, but the path does not exist")
  try:
    f = h5py.File(path, "r")
  except OSError as e:  # h5py's answer to a truncated, corrupt or non-HDF5 file
    raise errors.DataError(path, f"expected an HDF5 file, could not open it (not HDF5 or truncated: {e})"
                           ) from e
  if "data" not in f or not isinstance(f["data"], h5py.Group):
    keys = sorted(f.keys())
    f.close()
    raise errors.DataError(path, f"expected a 'data' group of demos, file holds {keys}")
  return f


def _demo_names(f: h5py.File, path: str, filter_key: str | None) -> list[str]:
  stored = sorted(f["data"].keys(), key=demo_sort_key)
  if not filter_key:  # None or "" (config default): every demo
    names = stored
  else:
    masks = sorted(f["mask"].keys()) if "mask" in f else []
    name = filter_key[len("mask/"):] if filter_key.startswith("mask/") else filter_key
    if name not in masks:
      raise errors.DataError(path, f"filter key not found; masks in the file: {masks or 'none'}",
                             key=f"mask/{name}")
    names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["mask"][name][()]]
    missing = [n for n in names if n not in f["data"]]
    if missing:
      raise errors.DataError(path, f"mask lists demos not in data/: {missing[:5]}", key=f"mask/{name}")
    names = sorted(set(names), key=demo_sort_key)
  if not names:
    raise errors.DataError(path, "expected at least one demo", key=filter_key)
  return names


def _dataset(group: h5py.Group, sub: str, path: str, demo: str, what: str) -> np.ndarray:
  if sub not in group or not isinstance(group[sub], h5py.Dataset):
    parent = sub.rpartition("/")[0]
    if parent and isinstance(group.get(parent), h5py.Group):
      holder, where = group[parent], f"{demo}/{parent}/"
    else:
      holder, where = group, f"{demo}/"
    have = sorted(holder.keys())
    raise errors.DataError(path, f"{what} not found; {where} holds {have}", episode=demo, key=sub)
  try:
    return group[sub][()]
  except (OSError, RuntimeError, ValueError) as e:  # damaged chunk inside an otherwise readable file
    raise errors.DataError(path, f"could not read the dataset (corrupt or truncated: {e})", episode=demo,
                           key=sub) from e


def read(path: str | os.PathLike, obs_keys: Sequence[str], *, action_key: str = "actions",
         filter_key: str | None = None, next_obs: bool = False, optional: Iterable[str] = ()
         ) -> episodes_lib.Dataset:
  """Read the demos (all, or those listed by ``filter_key`` such as "mask/train"), in numeric order.

  obs_keys: observation keys to load (obs/<key>); required in every demo.
  next_obs: also load next_obs/<key> for the same keys (required when asked).
  optional: any of "states", "rewards", "dones" to load when present; a demo lacking one is fine
    only if all demos lack it (mixed presence would misalign episodes).
  meta of the result: "env_args" (dict or None), "total" (attr or None), "masks" (names).
  """
  path = str(path)
  obs_keys = list(obs_keys)
  optional = list(optional)
  if not obs_keys:
    raise ValueError("read() needs at least one observation key")
  if set(optional) - set(OPTIONAL):
    raise ValueError(f"optional parts must be among {OPTIONAL}, got {optional}")
  with _open(path) as f:
    names = _demo_names(f, path, filter_key)
    eps = []
    for name in names:
      g = f["data"][name]
      ep = {"actions": _dataset(g, action_key, path, name, "action key")}
      for k in obs_keys:
        ep[f"obs/{k}"] = _dataset(g, f"obs/{k}", path, name, "observation key")
        if next_obs:
          ep[f"next_obs/{k}"] = _dataset(g, f"next_obs/{k}", path, name, "next observation key")
      for k in optional:
        if k in g:
          ep[k] = _dataset(g, k, path, name, k)
      if "num_samples" in g.attrs and int(g.attrs["num_samples"]) != len(ep["actions"]):
        raise errors.DataError(path, f"attr num_samples = {int(g.attrs['num_samples'])} but actions have "
                               f"{len(ep['actions'])} steps", episode=name, key=action_key)
      eps.append(ep)
    env_args = f["data"].attrs.get("env_args")
    meta = {
        "env_args": json.loads(env_args) if env_args is not None else None,
        "total": int(f["data"].attrs["total"]) if "total" in f["data"].attrs else None,
        "masks": sorted(f["mask"].keys()) if "mask" in f else [],
    }
  for k in optional:
    have = [k in ep for ep in eps]
    if any(have) and not all(have):
      i = have.index(False)
      raise errors.DataError(path, f"'{k}' is present in some demos but missing here", episode=names[i],
                             key=k)
  return episodes_lib.from_episodes(eps, path, names=names, meta=meta)


def write(path: str | os.PathLike, ds: episodes_lib.Dataset, *, env_args: Mapping | None = None,
          masks: Mapping[str, Sequence[str]] | None = None, demo_names: Sequence[str] | None = None,
          progress: bool = False) -> str:
  """Write ``ds`` (keys as in the module docstring) in Robomimic layout, atomically. Returns the path.

  rewards/dones are written even when ``ds`` lacks them (zeros; dones 1 on the last step), as every
  Robomimic demo carries them. The file appears only complete: it is written to a temporary file in the
  same directory and moved into place with os.replace.
  """
  path = os.path.abspath(str(path))
  episodes_lib.validate(ds)
  if "actions" not in ds.data or not any(k.startswith("obs/") for k in ds.data):
    raise errors.DataError(path, f"expected 'actions' and at least one 'obs/<key>' to write, got "
                           f"{sorted(ds.data)}")
  names = list(demo_names) if demo_names is not None else [f"demo_{i}" for i in range(ds.num_episodes)]
  if len(names) != ds.num_episodes or len(set(names)) != len(names):
    raise ValueError(f"need {ds.num_episodes} distinct demo names, got {len(names)}")
  for mask, members in (masks or {}).items():
    unknown = sorted(set(members) - set(names))
    if unknown:
      raise ValueError(f"mask '{mask}' names demos that are not written: {unknown[:5]}")
  fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp", dir=os.path.dirname(path))
  os.close(fd)
  try:
    with h5py.File(tmp, "w") as f:
      data = f.create_group("data")
      data.attrs["total"] = ds.num_steps
      data.attrs["env_args"] = json.dumps(dict(env_args or {}))
      it = range(ds.num_episodes)
      for i in tqdm.tqdm(it, desc="write demos", unit="demo", disable=not progress):
        ep = ds.episode(i)
        n = len(ep["actions"])
        g = data.create_group(names[i])
        g.attrs["num_samples"] = n
        if "rewards" not in ep:
          ep["rewards"] = np.zeros(n, np.float64)
        if "dones" not in ep:
          ep["dones"] = (np.arange(n) == n - 1).astype(np.int64)
        for key, arr in ep.items():
          # "obs/x" creates the obs group on the way. Frames (uint8 images) are gzip-compressed in
          # chunks of whole frames: PushT's 25,650 frames take 11 MiB instead of 700 (21 with h5py's
          # default chunks, which cut frames into tiles)
          if arr.dtype == np.uint8 and arr.ndim >= 3:
            g.create_dataset(key, data=arr, compression="gzip", compression_opts=6,
                             chunks=(min(len(arr), 128),) + arr.shape[1:])
          else:
            g.create_dataset(key, data=arr)
      if masks:
        mg = f.create_group("mask")
        for mask, members in masks.items():
          mg.create_dataset(mask, data=np.array([m.encode() for m in members], dtype="S"))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private (0600); a data file is not
    os.replace(tmp, path)
  except BaseException:
    if os.path.exists(tmp):
      os.remove(tmp)
    raise
  return path
