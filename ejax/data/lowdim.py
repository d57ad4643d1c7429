"""The trainer's one entry point for low-dimensional demonstrations: config in, device windows out.

``build(cfg)`` reads the file, selects the observation features, splits episodes as Diffusion Policy
does, fits normalisation on the training episodes, builds the padded window tables and only then puts
arrays on the device. Every check (readers, split, stats, normalised range) runs before anything is
returned, so nothing is trained on partial data.

cfg fields (an ml_collections.ConfigDict or any object with these attributes):
  format            "zarr" (Diffusion Policy replay buffer) | "robomimic_hdf5"
  path              file or store path
  obs_keys          observation specs, e.g. ("keypoint", "state[0:2]") (see obs_spec.py)
  action_key        "action" (zarr) / "actions" (robomimic)
  obs_horizon       To, e.g. 2          horizon   H, e.g. 16          n_action_steps  Ta, e.g. 8
  val_ratio         e.g. 0.02           max_train_episodes  e.g. 90; None or 0 = all
  split_seed        e.g. 42             filter_key  robomimic mask such as "mask/train"; None or "" = all
optional fields:
  val_set           "complement" (default, Diffusion Policy: every episode not trained on) | "held_out"
  stats_on          "train" (default) | "all" (Diffusion Policy fits its normaliser on every episode)
  allow_missing_chunks  zarr only: accept absent chunk files (see zarr_replay.read); default False
  augment           comma-separated dataset augmentations (ejax.data.augment), e.g. "pusht_mirror": a
                    transformed copy of every training episode each; default "" = none

Each split's WindowData holds only that split's steps, re-indexed, so training data contains no
validation step at all.
"""

from __future__ import annotations

import sys

import numpy as np

from ejax.data import augment, errors, normalize, obs_spec, robomimic_hdf5, sequence, split, windows
from ejax.data import episodes as episodes_lib

_NORMALISED_TOL = 1e-5  # float32 rounding of x * scale + offset at the range ends


def _get(cfg, name: str, default=None):
  return getattr(cfg, name, default)


def warn_if_cut_at_success(path, env_args: dict | None) -> bool:
  """Files from ``python -m ejax.data.generate`` before 2026-12-20 (env_kwargs name an ``ejax_env``, no
  ``ejax_generate`` entry) stop each demo at its first success; the arm tasks' defaults were measured on
  demos that run 10 steps past it. Says so on stderr, and returns whether it did."""
  kwargs = (env_args or {}).get("env_kwargs") or {}
  if "ejax_env" not in kwargs or "ejax_generate" in env_args:
    return False
  task = kwargs["ejax_env"]
  print(f"warning: {path} was generated before demonstrations ran past their first success (2026-12-20); "
        f"the {task} defaults were measured on ones that do (benchmarks/RESULTS.md): make it again with "
        f"python -m ejax.data.generate --task {task} --num 200 --out FILE", file=sys.stderr)
  return True


def read(cfg) -> tuple[episodes_lib.Dataset, dict[str, np.ndarray], np.ndarray]:
  """Read and validate the file; return (dataset, obs dict name -> (N, ...), actions (N, A))."""
  specs = obs_spec.parse_all(tuple(cfg.obs_keys))
  keys = obs_spec.names(specs)
  fmt = cfg.format
  if fmt == "zarr":
    if _get(cfg, "filter_key"):
      raise ValueError("filter_key applies to robomimic_hdf5 files only")
    action_key = cfg.action_key or "action"
    if action_key in keys:
      raise ValueError(f"action key '{action_key}' is also an observation key")
    from ejax.data import zarr_replay  # imported only when needed: HDF5-only machines lack zarr

    ds = zarr_replay.read(cfg.path, keys + [action_key],
                          allow_missing_chunks=bool(_get(cfg, "allow_missing_chunks", False)))
    obs = {k: ds.data[k] for k in keys}
    act = ds.data[action_key]
  elif fmt == "robomimic_hdf5":
    action_key = cfg.action_key or "actions"
    ds = robomimic_hdf5.read(cfg.path, keys, action_key=action_key,
                             filter_key=_get(cfg, "filter_key") or None)
    warn_if_cut_at_success(cfg.path, ds.meta.get("env_args"))
    obs = {k: ds.data[f"obs/{k}"] for k in keys}
    act = ds.data["actions"]
  else:
    raise ValueError(f"data format must be 'zarr' or 'robomimic_hdf5', got {fmt!r}")
  for k, v in obs.items():
    if v.ndim < 1 or not np.issubdtype(v.dtype, np.number):
      raise errors.DataError(cfg.path, f"expected numeric low-dim observations, got {v.dtype} {v.shape}",
                             key=k)
  if not np.issubdtype(act.dtype, np.number):
    raise errors.DataError(cfg.path, f"expected numeric actions, got {act.dtype}", key=action_key)
  return ds, obs, act.reshape(len(act), -1)


def _windows(lengths_E: np.ndarray, mask_E: np.ndarray, obs_NxO, act_NxA, stats, cfg):
  sub_ends = np.cumsum(lengths_E[mask_E]).astype(np.int64)
  step_mask = np.repeat(mask_E, lengths_E)
  pad_before, pad_after = sequence.padding(cfg.horizon, cfg.obs_horizon, cfg.n_action_steps)
  win = sequence.window_table(sub_ends, cfg.horizon, pad_before, pad_after)
  obs = normalize.normalize(obs_NxO[step_mask], stats["obs"]).astype(np.float32)
  act = normalize.normalize(act_NxA[step_mask], stats["action"]).astype(np.float32)
  return obs, act, win


def build(cfg) -> tuple[windows.WindowData, windows.WindowData, dict, dict]:
  """-> (train, val, stats {"obs": ..., "action": ...}, info). See the module docstring."""
  if not 1 <= cfg.obs_horizon <= cfg.horizon or not 1 <= cfg.n_action_steps <= cfg.horizon:
    raise ValueError(f"need 1 <= obs_horizon, n_action_steps <= horizon; got To={cfg.obs_horizon}, "
                     f"Ta={cfg.n_action_steps}, H={cfg.horizon}")
  ds, obs, act_NxA = read(cfg)
  masks = split.split(ds.num_episodes, cfg.val_ratio, _get(cfg, "max_train_episodes"), cfg.split_seed,
                      _get(cfg, "val_set", "complement"))
  if not masks.train.any():
    raise errors.DataError(cfg.path, f"split leaves no training episode out of {ds.num_episodes}")
  lengths_E, train_E, val_E = ds.lengths, masks.train, masks.val
  names = augment.names(_get(cfg, "augment", ""))
  if names:  # copies of the training episodes, appended: they train, never validate
    lengths_E, obs, act_NxA, copy_of = augment.apply(names, lengths_E, obs, act_NxA, masks.train)
    copies = np.arange(len(lengths_E)) >= ds.num_episodes
    train_E, val_E = masks.train[copy_of] | copies, masks.val[copy_of] & ~copies
  obs_NxO = obs_spec.select(obs, cfg.obs_keys, batch_ndim=1).astype(np.float32)
  act_NxA = act_NxA.astype(np.float32)
  stats_on = _get(cfg, "stats_on", "train")
  if stats_on not in ("train", "all"):
    raise ValueError(f"stats_on must be 'train' or 'all', got {stats_on!r}")
  fit_steps = np.repeat(train_E, lengths_E) if stats_on == "train" else slice(None)
  stats = {"obs": normalize.fit(obs_NxO[fit_steps]), "action": normalize.fit(act_NxA[fit_steps])}

  train_np = _windows(lengths_E, train_E, obs_NxO, act_NxA, stats, cfg)
  val_np = _windows(lengths_E, val_E, obs_NxO, act_NxA, stats, cfg)
  if len(train_np[2]) == 0:
    lens = ds.lengths[masks.train]
    raise errors.DataError(cfg.path, f"no training window of horizon {cfg.horizon} fits the training "
                           f"episodes (lengths {lens.min()}..{lens.max()})")
  if stats_on == "train":
    for name, x in (("obs", train_np[0]), ("action", train_np[1])):
      if np.abs(x).max() > 1 + _NORMALISED_TOL:  # a fitting bug, never bad data: fail loudly
        raise AssertionError(f"normalised training {name} reach {np.abs(x).max()}, outside [-1, 1]")

  info = {
      "source": ds.source,
      "num_episodes": ds.num_episodes,
      "num_train_episodes": int(masks.train.sum()),
      "augment": ",".join(names),
      "num_train_episodes_augmented": int(train_E.sum()),
      "num_val_episodes": int(masks.val.sum()),
      "num_held_out_episodes": int(masks.held_out.sum()),
      "num_train_windows": int(len(train_np[2])),
      "num_val_windows": int(len(val_np[2])),
      "num_train_steps": int(len(train_np[0])),
      "obs_dim": int(obs_NxO.shape[1]),
      "action_dim": int(act_NxA.shape[1]),
      "train_episodes": np.nonzero(masks.train)[0].tolist(),
      "val_episodes": np.nonzero(masks.val)[0].tolist(),
      "obs_keys": [str(s) for s in obs_spec.parse_all(tuple(cfg.obs_keys))],
  }
  train = windows.from_numpy(*train_np)
  val = windows.from_numpy(*val_np)
  return train, val, stats, info
