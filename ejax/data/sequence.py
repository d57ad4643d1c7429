"""Training windows with Diffusion Policy's episode-aware edge padding, as a table of step indices.

Diffusion Policy (diffusion_policy/common/sampler.py: create_indices + SequenceSampler) takes, in each
episode of length L, every window start ``i`` in ``[-pad_before, L - horizon + pad_after]`` and fills
the steps that fall before the episode with its first step and those after it with its last step.
With ``pad_before = obs_horizon - 1`` the first window's observations begin at the episode's first
step; with ``pad_after = n_action_steps - 1`` the last executed chunk may run off the end. Windows
never cross episodes.

The same windows are written here as global step indices: row w of ``win_WxH`` is
``start_e + clip(i + arange(H), 0, L - 1)``, padding resolved as repeated indices, which is what
``windows.WindowData`` gathers from on the device.
"""

from __future__ import annotations

import numpy as np


def padding(horizon: int, obs_horizon: int, n_action_steps: int) -> tuple[int, int]:
  """Diffusion Policy's (pad_before, pad_after), clipped to horizon - 1 as create_indices does."""
  clip = lambda p: min(max(p, 0), horizon - 1)
  return clip(obs_horizon - 1), clip(n_action_steps - 1)


def windows_per_episode(lengths_E: np.ndarray, horizon: int, pad_before: int, pad_after: int) -> np.ndarray:
  """Count of windows in each episode: max(0, L - H + pad_before + pad_after + 1)."""
  pad_before = min(max(pad_before, 0), horizon - 1)
  pad_after = min(max(pad_after, 0), horizon - 1)
  lengths_E = np.asarray(lengths_E, np.int64)
  return np.maximum(lengths_E - horizon + pad_before + pad_after + 1, 0)


def window_table(episode_ends: np.ndarray, horizon: int, pad_before: int = 0, pad_after: int = 0,
                 episode_mask: np.ndarray | None = None) -> np.ndarray:
  """win_WxH int32: global step indices of every window of the episodes in ``episode_mask``.

  Rows come episode by episode, window starts ascending, as in Diffusion Policy's index list.
  """
  if horizon < 1:
    raise ValueError(f"horizon must be >= 1, got {horizon}")
  ends = np.asarray(episode_ends, np.int64)
  if ends.size and ends[-1] >= np.iinfo(np.int32).max:
    raise ValueError(f"{int(ends[-1])} steps do not fit int32 window indices")
  pad_before = min(max(pad_before, 0), horizon - 1)
  pad_after = min(max(pad_after, 0), horizon - 1)
  starts = np.concatenate([[0], ends[:-1]])
  lengths = ends - starts
  mask = np.ones(len(ends), bool) if episode_mask is None else np.asarray(episode_mask, bool)
  if mask.shape != ends.shape:
    raise ValueError(f"episode mask has shape {mask.shape}, expected {ends.shape}")
  offsets_H = np.arange(horizon)
  rows = [np.zeros((0, horizon), np.int64)]
  for e in np.nonzero(mask)[0]:
    first = np.arange(-pad_before, lengths[e] - horizon + pad_after + 1)  # window starts, may be empty
    rows.append(starts[e] + np.clip(first[:, None] + offsets_H[None, :], 0, lengths[e] - 1))
  return np.concatenate(rows, axis=0).astype(np.int32)


def state_windows(episode_ends: np.ndarray, horizon: int, obs_horizon: int, every: int,
                  max_episodes: int | None = None) -> np.ndarray:
  """win_SxH: one window per ``every``-th step t of the first ``max_episodes`` episodes, the window whose
  ``obs_horizon``-th step is t (the observation history ending at t, as a policy sees it in evaluation, then
  the chunk that starts with it), edges padded as the training windows are. What the analysis scripts in
  ``benchmarks/`` measure a policy on."""
  ends_E = np.asarray(episode_ends)[:max_episodes]
  win_WxH = window_table(ends_E, horizon, pad_before=obs_horizon - 1, pad_after=horizon - obs_horizon)
  lengths_E = np.diff(np.concatenate([[0], ends_E]))
  t_W = win_WxH[:, obs_horizon - 1] - np.repeat(ends_E - lengths_E, lengths_E)  # one window per step
  return win_WxH[t_W % every == 0]
