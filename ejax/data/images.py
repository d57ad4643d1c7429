"""Image observations on the device: uint8 frames beside the low-dim windows, gathered in the graph.

A PushT frame is 96 x 96 x 3 bytes, so even all 25,650 frames (0.7 GB) fit in accelerator memory: the
"loader" is the same in-graph gather as for low-dim data (``windows.gather``) plus a uint8 -> [0, 1]
float conversion inside the step. No host round trip, no worker processes, nothing to keep busy.

``build(cfg)`` returns what ``lowdim.build`` does, with each split's WindowData wrapped together with
its frames (same step rows, so one window table indexes both). ``cfg.image_key`` names the image array
(default "img"); ``cfg.obs_keys`` are the low-dim features beside it (PushT: ("state[0:2]",)).
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from ejax.data import augment, errors, lowdim, windows


@flax.struct.dataclass
class ImageWindowData:
  lowdim: windows.WindowData
  img_TxHxWxC: jax.Array  # uint8, one frame per row of lowdim.obs_TxO

  @property
  def num_windows(self) -> int:
    return self.lowdim.num_windows


def attach(data: windows.WindowData, img_TxHxWxC: np.ndarray) -> ImageWindowData:
  if img_TxHxWxC.dtype != np.uint8:
    raise ValueError(f"frames must be uint8, got {img_TxHxWxC.dtype}")
  if len(img_TxHxWxC) != data.obs_TxO.shape[0]:
    raise ValueError(f"{len(img_TxHxWxC)} frames for {data.obs_TxO.shape[0]} low-dim steps")
  return ImageWindowData(lowdim=data, img_TxHxWxC=jnp.asarray(img_TxHxWxC))


def gather(data: ImageWindowData, idx_B: jax.Array, obs_horizon: int) -> dict[str, jax.Array]:
  """lowdim batch plus "image": (B, To, H, W, C) float32 in [0, 1]."""
  batch = windows.gather(data.lowdim, idx_B, obs_horizon)
  steps_BxTo = data.lowdim.win_WxH[idx_B, :obs_horizon]
  batch["image"] = data.img_TxHxWxC[steps_BxTo].astype(jnp.float32) / 255.0
  return batch


def read_frames(cfg, episode_ids: list[int]) -> np.ndarray:
  """uint8 frames of the given episodes (ascending ids), rows in the order lowdim.build uses."""
  key = getattr(cfg, "image_key", "img") or "img"
  if cfg.format == "zarr":
    from ejax.data import zarr_replay
    ds = zarr_replay.read(cfg.path, [key], uint8_keys=[key], episodes=list(episode_ids))
    return ds.data[key]
  if cfg.format == "robomimic_hdf5":
    from ejax.data import robomimic_hdf5
    ds = robomimic_hdf5.read(cfg.path, [key], action_key=cfg.action_key or "actions",
                             filter_key=getattr(cfg, "filter_key", None) or None)
    frames = ds.subset(np.isin(np.arange(ds.num_episodes), episode_ids)).data[f"obs/{key}"]
    if frames.dtype != np.uint8:
      raise errors.DataError(cfg.path, f"expected uint8 frames, got {frames.dtype}", key=f"obs/{key}")
    return frames
  raise ValueError(f"image data needs format 'zarr' or 'robomimic_hdf5', got {cfg.format!r}")


def build(cfg):
  """-> (train ImageWindowData, val ImageWindowData, stats, info)."""
  names = augment.names(getattr(cfg, "augment", ""))
  for name in names:
    augment.resolve(name, "frames")  # before any reading: an augmentation without frames cannot serve here
  train, val, stats, info = lowdim.build(cfg)
  train_img = augment.frames(names, read_frames(cfg, info["train_episodes"]))  # lowdim's copy order
  val_img = read_frames(cfg, info["val_episodes"]) if info["val_episodes"] else train_img[:0]
  info = dict(info, image_shape=list(train_img.shape[1:]))
  return attach(train, train_img), attach(val, val_img), stats, info
