"""A synthetic dataset with two well separated modes for the same observation (multimodality probe).

Each window is one H-step chunk: with probability ``mode_prob`` a straight line from the origin
to (+0.8, +0.8), otherwise to (-0.8, -0.8). Observations carry no information about the mode, so
the best a unimodal regressor can do is the probability-weighted average of the two lines.
"""

from __future__ import annotations

import numpy as np

LINE_END = 0.8


def mode_chunks(horizon: int) -> np.ndarray:
  """(2, H, 2): the chunk of mode 0 (up-right) and mode 1 (down-left)."""
  ramp_H = (np.arange(horizon, dtype=np.float32) + 1.0) / horizon * LINE_END
  up_Hx2 = np.stack([ramp_H, ramp_H], axis=-1)
  return np.stack([up_Hx2, -up_Hx2])


def bimodal_steps(num_windows: int, horizon: int, obs_dim: int, mode_prob: float, seed: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
  """Returns (obs_TxO, act_TxA, win_WxH, mode_W): a step table where window w is rows w*H .. w*H+H-1."""
  rng = np.random.default_rng(seed)
  mode_W = (rng.random(num_windows) >= mode_prob).astype(np.int32)  # 0 with probability mode_prob
  act_WxHxA = mode_chunks(horizon)[mode_W]
  obs_TxO = np.zeros((num_windows * horizon, obs_dim), np.float32)
  win_WxH = np.arange(num_windows * horizon, dtype=np.int32).reshape(num_windows, horizon)
  return obs_TxO, act_WxHxA.reshape(-1, 2), win_WxH, mode_W


def classify_steps(chunks_NxHx2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Per action step: the nearest mode (N, H) and the distance to it (N, H).

  The energy score is a proper scoring rule for each step's marginal (the paper draws the noise
  independently per step), so multimodality is judged per step; whether a chunk commits to one mode is
  ``single_mode_fraction``."""
  modes_2xHx2 = mode_chunks(chunks_NxHx2.shape[1])
  dist_Nx2xH = np.linalg.norm(chunks_NxHx2[:, None] - modes_2xHx2[None], axis=-1)
  return dist_Nx2xH.argmin(1), dist_Nx2xH.min(1)


def single_mode_fraction(mode_NxH: np.ndarray) -> float:
  """Fraction of chunks whose every step is nearest to the same mode (``classify_steps``' first output).
  Independent per-step draws give p^H + (1-p)^H."""
  return float((np.asarray(mode_NxH) == np.asarray(mode_NxH)[:, :1]).all(1).mean())
