"""Window table with Diffusion Policy's edge padding, and Diffusion Policy's episode split."""

from __future__ import annotations

import numpy as np
import pytest

from ejax.data import sequence, split, zarr_replay


def test_hand_written_table():
  # Episodes of 3, 5 and 1 steps; H=4, To=2, Ta=2 -> pad_before=1, pad_after=1.
  pb, pa = sequence.padding(horizon=4, obs_horizon=2, n_action_steps=2)
  assert (pb, pa) == (1, 1)
  win = sequence.window_table(np.array([3, 8, 9]), 4, pb, pa)
  expected = np.array([
      [0, 0, 1, 2],  # episode 0 start: first step repeated once (pad_before)
      [0, 1, 2, 2],  # episode 0 end: last step repeated once (pad_after)
      [3, 3, 4, 5],
      [3, 4, 5, 6],
      [4, 5, 6, 7],
      [5, 6, 7, 7],
      # episode 2 (1 step) is shorter than H - pad_before - pad_after: no window, as in DP
  ])
  assert win.dtype == np.int32
  np.testing.assert_array_equal(win, expected)
  masked = sequence.window_table(np.array([3, 8, 9]), 4, pb, pa, episode_mask=np.array([False, True, True]))
  np.testing.assert_array_equal(masked, expected[2:])


def _reference(lengths, horizon, pad_before, pad_after):
  """Edge-pad each episode's step indices, then take every length-H window: DP's sampler in other words."""
  rows, start = [], 0
  for n in lengths:
    padded = np.pad(np.arange(start, start + n), (pad_before, pad_after), mode="edge")
    rows += [padded[i:i + horizon] for i in range(len(padded) - horizon + 1)]
    start += n
  return np.array(rows, np.int64).reshape(-1, horizon)


@pytest.mark.parametrize("horizon,to,ta", [(16, 2, 8), (4, 2, 2), (1, 1, 1), (10, 1, 10), (5, 8, 8)])
def test_matches_reference(horizon, to, ta):
  lengths = np.random.RandomState(horizon).randint(1, 30, size=12)
  pb, pa = sequence.padding(horizon, to, ta)
  win = sequence.window_table(np.cumsum(lengths), horizon, pb, pa)
  np.testing.assert_array_equal(win, _reference(lengths, horizon, pb, pa))
  assert len(win) == sequence.windows_per_episode(lengths, horizon, pb, pa).sum()


def test_pusht_window_count(pusht_zarr):
  ends = zarr_replay.read(pusht_zarr, ["action"]).episode_ends
  lengths = np.diff(np.concatenate([[0], ends]))
  win = sequence.window_table(ends, 16, *sequence.padding(16, 2, 8))
  # DP: per episode, starts run from -pad_before to L - H + pad_after: L - 16 + 1 + 7 + 1 windows.
  assert len(win) == np.sum(lengths - 7) == 25650 - 7 * 206
  assert win.max() == 25649 and win.min() == 0
  episode_of = np.searchsorted(ends, win, side="right")
  assert (episode_of == episode_of[:, :1]).all()  # no window crosses an episode boundary


def test_val_mask_dp_semantics():
  assert not split.get_val_mask(10, 0.0, 42).any()
  assert split.get_val_mask(10, 0.01, 0).sum() == 1  # at least one
  assert split.get_val_mask(2, 0.9, 0).sum() == 1  # at least one left for training
  # PushT config (206 episodes, val_ratio 0.02, seed 42): round(4.12) = 4 held-out episodes, drawn by
  # np.random.default_rng(42).choice(206, 4, replace=False) as in DP.
  val = split.get_val_mask(206, 0.02, 42)
  np.testing.assert_array_equal(np.nonzero(val)[0], [18, 90, 134, 157])


def test_pusht_split_matches_dp():
  s = split.split(206, 0.02, 90, 42)
  assert s.train.sum() == 90 and s.held_out.sum() == 4 and s.val.sum() == 116
  assert not (s.train & s.held_out).any()
  np.testing.assert_array_equal(s.val, ~s.train)
  rng = np.random.default_rng(42)  # DP's downsample_mask, spelled out: choose among the 202 non-val ones
  candidates = np.nonzero(~s.held_out)[0]
  picked = candidates[rng.choice(202, 90, replace=False)]
  np.testing.assert_array_equal(np.nonzero(s.train)[0], np.sort(picked))
  assert np.nonzero(s.train)[0][:5].tolist() == [7, 9, 10, 11, 13]
  held = split.split(206, 0.02, 90, 42, val_set="held_out")
  np.testing.assert_array_equal(held.val, held.held_out)


def test_downsample_mask():
  mask = np.array([True, False, True, True, False, True])
  np.testing.assert_array_equal(split.downsample_mask(mask, None, 0), mask)
  np.testing.assert_array_equal(split.downsample_mask(mask, 10, 0), mask)
  small = split.downsample_mask(mask, 2, 3)
  assert small.sum() == 2 and not (small & ~mask).any()
  np.testing.assert_array_equal(split.split(6, 0.0, 0, 1).train, np.ones(6, bool))  # 0 = all episodes
