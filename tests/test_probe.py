"""ejax.probe: rollout sides on hand-made paths, the probe state's symmetry, the two-mode table."""

import jax.numpy as jnp
import ml_collections
import numpy as np

from ejax import probe, sweep, toy_data
from envs.pusht import geometry


def test_sides_of_hand_made_paths():
  start, target = np.array([100.0, 100.0]), np.array([100.0, 0.0])  # facing up the picture (rows = y)
  t = np.linspace(0, 1, 10)[:, None]
  right = start + t * np.array([60.0, -50.0])       # +x: the right as drawn
  left = start + t * np.array([-60.0, -50.0])
  straight = start + t * np.array([5.0, -80.0])      # under the 20 px threshold
  back_and_right = np.concatenate([start + t * [-15.0, 0.0], start + [-15.0, 0.0] + t * [60.0, -40.0]])[:10]
  out_and_back = start + np.sin(np.pi * t) * np.array([-45.0, 0.0])  # the largest excursion counts
  paths = np.stack([right, left, straight, out_and_back])
  np.testing.assert_array_equal(probe.sides(paths, start, target), [1, 0, 2, 0])
  np.testing.assert_array_equal(probe.sides(back_and_right[None], start, target, threshold=10.0), [0])
  assert probe.fractions(np.array([1, 0, 2, 0])) == {"left": 0.5, "right": 0.25, "neither": 0.25}
  # mirrored about the line start -> target, left and right swap
  mirrored = paths * np.array([-1.0, 1.0]) + np.array([200.0, 0.0])
  np.testing.assert_array_equal(probe.sides(mirrored, start, target), [0, 1, 2, 1])


def test_probe_state_is_symmetric_about_the_agent_block_line():
  s = probe.probe_state()
  cog = probe.block_cog(s)
  axis = (cog - s[:2]) / np.linalg.norm(cog - s[:2])
  corners = np.asarray(geometry.corners(jnp.asarray(s[2:])))
  lateral = (corners - s[:2]) @ np.array([-axis[1], axis[0]])
  np.testing.assert_allclose(np.sort(lateral), np.sort(-lateral), atol=1e-3)  # the T mirrors onto itself
  assert 30.0 < np.linalg.norm(cog - s[:2]) and np.all((s[:2] > 20) & (s[:2] < 490))


def test_toy_table_reads_modes_from_samples():
  horizon = 4
  modes = toy_data.mode_chunks(horizon)
  on = np.concatenate([np.repeat(modes[:1], 30, 0), np.repeat(modes[1:], 70, 0)])  # the data's 30/70
  between = np.zeros((100, horizon, 2))  # the average-like collapse of alpha = 2
  group = sweep.Trained("toy", ml_collections.ConfigDict({"data": {"mode_prob": 0.3}}), None, None, None,
                        [{"seed": s, "loss.alpha": a} for a in (1.0, 2.0) for s in (0, 1)], None, {})
  rows = probe.toy_table(group, np.stack([on, on, between, between]))
  assert [r["loss.alpha"] for r in rows] == [1.0, 2.0]
  assert rows[0]["on_mode"] == 1.0 and abs(rows[0]["mode0"] - 0.3) < 1e-9 and rows[0]["data_mode0"] == 0.3
  assert rows[1]["on_mode"] == 0.0
