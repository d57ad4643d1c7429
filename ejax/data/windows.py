"""Windowed training data that lives on the device, and the in-graph batch gather.

A dataset is a flat table of steps (all episodes concatenated) plus an index table of
windows: ``win_WxH[w]`` holds the global step indices of window ``w`` (H = horizon), with
Diffusion Policy's edge padding already resolved into repeated indices. A batch is then one
gather, ``obs_TxO[win_WxH[idx_B, :To]]``, inside the compiled train step: no host round trip.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np


@flax.struct.dataclass
class WindowData:
  obs_TxO: jax.Array  # normalised observations, one row per recorded step
  act_TxA: jax.Array  # normalised actions, one row per recorded step
  win_WxH: jax.Array  # int32 global step indices of each training window

  @property
  def num_windows(self) -> int:
    return int(self.win_WxH.shape[0])


def from_numpy(obs_TxO: np.ndarray, act_TxA: np.ndarray, win_WxH: np.ndarray) -> WindowData:
  if len(obs_TxO) != len(act_TxA):
    raise ValueError(f"obs has {len(obs_TxO)} steps but actions have {len(act_TxA)}")
  if win_WxH.size and (win_WxH.min() < 0 or win_WxH.max() >= len(obs_TxO)):
    raise ValueError("window indices fall outside the step table")
  return WindowData(
      obs_TxO=jnp.asarray(obs_TxO, jnp.float32),
      act_TxA=jnp.asarray(act_TxA, jnp.float32),
      win_WxH=jnp.asarray(win_WxH, jnp.int32),
  )


def gather(data: WindowData, idx_B: jax.Array, obs_horizon: int) -> dict[str, jax.Array]:
  """Batch of windows: obs (B, To, O) from the first To steps, action (B, H, A)."""
  steps_BxH = data.win_WxH[idx_B]
  return {
      "obs": data.obs_TxO[steps_BxH[:, :obs_horizon]],
      "action": data.act_TxA[steps_BxH],
  }


def epoch_indices(key: jax.Array, num_windows: int, epoch: jax.Array, step_in_epoch: jax.Array,
                  batch_size: int) -> jax.Array:
  """Window ids of one batch: a fresh permutation per epoch, consecutive slices of it per step.

  Pure in (key, epoch, step): a resumed run draws exactly the batches an uninterrupted one would.
  When the dataset holds fewer windows than a batch, positions wrap around the permutation.
  """
  perm_W = jax.random.permutation(jax.random.fold_in(key, epoch), num_windows)
  pos_B = (step_in_epoch * batch_size + jnp.arange(batch_size)) % num_windows
  return perm_W[pos_B]
