"""From a ``data`` config section to device-resident training windows: one entry point for every format."""

from __future__ import annotations

import pathlib

import ml_collections
import numpy as np

from ejax import toy_data
from ejax.data import errors, normalize, windows


def build(data_cfg: ml_collections.ConfigDict, seed: int = 0):
  """Returns (train WindowData, val WindowData, stats, info). Data is normalised with stats fitted on
  the training split; ``stats`` is what the checkpoint stores to map back to env units."""
  if data_cfg.format == "synthetic_bimodal":
    return _bimodal(data_cfg, seed)
  if not pathlib.Path(data_cfg.path).exists() and data_cfg.get("make_command", ""):
    raise errors.DataError(data_cfg.path, f"data not found; make it with:\n      {data_cfg.make_command}")
  if not pathlib.Path(data_cfg.path).exists():
    from ejax.data import download  # says where it looked and how to fetch the data
    raise errors.DataError(data_cfg.path, download.missing_data_message(data_cfg.path))
  if data_cfg.get("image_key", ""):
    from ejax.data import images  # frames beside the low-dim features, on the device
    return images.build(data_cfg)
  from ejax.data import lowdim  # the real-data readers (zarr, Robomimic HDF5)
  return lowdim.build(data_cfg)


def gather(data, idx_B, obs_horizon: int) -> dict:
  """One batch of windows, in the graph: {"obs", "action"} (+ "image" (B, To, H, W, C) in [0, 1] for
  image data)."""
  from ejax.data import images
  if isinstance(data, images.ImageWindowData):
    return images.gather(data, idx_B, obs_horizon)
  return windows.gather(data, idx_B, obs_horizon)


def _bimodal(data_cfg, seed):
  def split(n, s):
    obs, act, win, _ = toy_data.bimodal_steps(n, data_cfg.horizon, data_cfg.obs_dim, data_cfg.mode_prob, s)
    return obs, act, win

  obs, act, win = split(data_cfg.num_windows, seed)
  stats = {"obs": normalize.fit(obs), "action": normalize.fit(np.concatenate([act, -act]))}
  def to_windows(obs, act, win):
    return windows.from_numpy(normalize.normalize(obs, stats["obs"]),
                              normalize.normalize(act, stats["action"]), win)
  train = to_windows(obs, act, win)
  val = to_windows(*split(max(data_cfg.num_windows // 8, 1), seed + 1))
  info = {"num_train_windows": train.num_windows, "num_val_windows": val.num_windows,
          "obs_dim": int(obs.shape[1]), "action_dim": int(act.shape[1]), "source": "synthetic_bimodal"}
  return train, val, stats, info
