"""ejax.diagnose on hand-made results: bands, the worst episodes, the table and the map."""

import csv
import json

import cv2
import numpy as np
import pytest

import envs.robomimic.lift
from ejax import diagnose
from envs.pusht import env as pusht_env

RESULTS = {"max_reward": np.array([0.05, 1.0, 0.5, 0.95, 0.0, 1.0]),
           "success": np.array([0, 1, 0, 0, 0, 1], np.float32),
           "final_coverage": np.array([0.0, 0.97, 0.4, 0.9, 0.0, 0.99]),
           "length": np.array([300, 120, 300, 300, 300, 80])}


def test_bands_and_worst_by_hand():
  assert diagnose.bands(RESULTS) == {"never_scored": 2, "partial": 1, "close": 1, "success": 2}
  assert list(diagnose.worst(RESULTS["max_reward"], 3)) == [4, 0, 2]
  assert list(diagnose.worst(np.array([0.2, 0.1, 0.1]), 2)) == [1, 2]  # ties in episode order


def test_write_table_map_and_summary_without_videos(tmp_path):
  init = pusht_env.PushT.initial_states(6)
  seeds = np.arange(100000, 100006)
  summary = diagnose.write(tmp_path, pusht_env.PushT, seeds, init, RESULTS, None, 2, caption="test")
  with open(tmp_path / "episodes.csv") as f:
    rows = list(csv.DictReader(f))
  assert list(rows[0]) == ["episode", "seed", "agent_x", "agent_y", "block_x", "block_y", "block_angle",
                           "max_reward", "success", "final_coverage", "length"]
  assert [int(r["seed"]) for r in rows] == list(seeds)
  np.testing.assert_allclose([float(r["block_y"]) for r in rows], init[:, 3], rtol=1e-5)
  assert [float(r["max_reward"]) for r in rows] == pytest.approx(RESULTS["max_reward"])
  assert summary == json.loads((tmp_path / "diagnosis.json").read_text())
  # the worst are listed whether or not there are videos (here all 6, fewer than NUM_LISTED)
  assert [w["episode"] for w in summary["worst"]] == [4, 0, 2, 3, 1, 5] and summary["videos"] == []
  img = cv2.imread(str(tmp_path / "starts.png"))
  assert img is not None and img.shape[1] > img.shape[0]  # histogram and map side by side


def test_pusht_trace_features_by_hand():
  # two episodes of 3 steps: the first pushes the block 30 px right and turns it 0.5 rad, then ends (length
  # 2: its third step is after done and must not count); the second never touches the block
  initial = np.array([[100, 100, 200, 200, 0.0], [50, 50, 300, 300, 1.0]])
  states = np.array([
      [[110, 100, 210, 200, 0.2], [50, 60, 300, 300, 1.0]],
      [[140, 100, 230, 200, 0.5], [50, 80, 300, 300, 1.0]],
      [[400, 100, 500, 200, 3.0], [50, 80, 300, 300, 1.0]],
  ], np.float64)
  f = pusht_env.PushT.trace_features(initial, states, np.array([2, 3]))
  np.testing.assert_allclose(f["block_moved_px"], [30.0, 0.0])
  np.testing.assert_allclose(f["block_turned_rad"], [0.5, 0.0])
  np.testing.assert_allclose(f["agent_travel_px"], [40.0, 30.0])
  np.testing.assert_allclose(f["block_goal_min_px"], [np.hypot(26, 56), np.hypot(44, 44)])


def test_trace_features_become_columns_and_band_medians(tmp_path):
  init = pusht_env.PushT.initial_states(2)
  states = np.repeat(init[None], 4, 0)
  states[1:, 1, 2] += 10.0  # the second episode's block moves 10 px and stays
  trace = {"initial_state": init, "state": states, "done": np.zeros((4, 2), bool)}
  res = {"max_reward": np.array([0.0, 1.0]), "success": np.array([0.0, 1.0]),
         "final_coverage": np.zeros(2), "length": np.array([4, 4])}
  summary = diagnose.write(tmp_path, pusht_env.PushT, np.arange(2), init, res, trace, 0)
  with open(tmp_path / "episodes.csv") as f:
    rows = list(csv.DictReader(f))
  assert [float(r["block_moved_px"]) for r in rows] == pytest.approx([0.0, 10.0], abs=1e-4)
  assert summary["band_medians"]["never_scored"]["block_moved_px"] == 0.0
  assert summary["band_medians"]["success"]["block_moved_px"] == pytest.approx(10.0, abs=1e-4)
  assert summary["videos"] == []  # none asked for


def test_robomimic_trace_features_by_hand():
  # two Lift episodes of 4 recorded steps (qpos: arm 7, fingers 2, cube pos 3 + quat 4). The first lifts
  # the cube 5 cm while its arm turns 0.1 rad a step, then succeeds at length 3 (its 4th step, after done,
  # must not count); the second pushes the cube 3-4 cm sideways, then its arm stays put with the fingers
  # closed: a policy come to rest
  qpos = np.zeros((4, 2, 16))
  qpos[:, :, 9:12] = [0.0, 0.0, 0.82]
  qpos[:, 0, 0] = [0.0, 0.1, 0.2, 1.0]
  qpos[:, 0, 11] += [0.0, 0.02, 0.05, 0.5]
  qpos[:, 0, 7:9] = [0.04, -0.04]
  qpos[1:, 1, 9:11] = [0.03, 0.04]
  qpos[:, 1, 1] = [0.0, 0.3, 0.3, 0.3]
  qpos[:, 1, 7:9] = [0.01, -0.01]
  f = envs.robomimic.lift.Lift.trace_features(np.zeros((2, 10)), qpos, np.array([3, 4]))
  np.testing.assert_allclose(f["object_rise_m"], [0.05, 0.0], atol=1e-12)
  np.testing.assert_allclose(f["object_rise_end_m"], [0.05, 0.0], atol=1e-12)  # at length 3, not step 4
  np.testing.assert_allclose(f["object_slide_m"], [0.0, 0.05], atol=1e-12)
  np.testing.assert_allclose(f["arm_travel_end_rad"], [0.2, 0.3], atol=1e-12)  # STILL_STEPS covers all
  np.testing.assert_allclose(f["finger_gap_end_m"], [0.08, 0.02])
  assert envs.robomimic.lift.Lift.STILL_STEPS == 20
  # only the last STILL_STEPS steps count: an arm that moved early and then rested shows ~0
  long = np.zeros((30, 1, 16))
  long[:5, 0, 0] = np.linspace(0, 1, 5)
  long[5:, 0, 0] = 1.0
  assert envs.robomimic.lift.Lift.trace_features(None, long, np.array([30]))["arm_travel_end_rad"] == 0.0


def test_square_trace_features_say_where_the_nut_ends_against_the_peg():
  from envs.robomimic import square
  # two episodes of 2 recorded steps; each ends with the nut 3-4 cm off the peg's axis (5 cm), the first
  # turned 100 degrees about z (10 off the faces), the second tilted 20 degrees about x (level yaw 0)
  qpos = np.zeros((2, 2, 16))
  qpos[:, :, 9:12] = [*square.PEG_POS_3[:2], 0.9]
  qpos[-1, :, 9:11] += [0.03, 0.04]
  yaw, tilt = np.radians(100) / 2, np.radians(20) / 2
  qpos[:, 0, 12:16] = [np.cos(yaw), 0, 0, np.sin(yaw)]
  qpos[:, 1, 12:16] = [np.cos(tilt), np.sin(tilt), 0, 0]
  f = square.Square.trace_features(None, qpos, np.array([2, 2]))
  np.testing.assert_allclose(f["nut_peg_xy_end_m"], [0.05, 0.05], atol=1e-12)
  np.testing.assert_allclose(f["nut_yaw_off_end_deg"], [10.0, 0.0], atol=1e-9)
  np.testing.assert_allclose(f["nut_tilt_end_deg"], [0.0, 20.0], atol=1e-9)
  assert "object_rise_end_m" in f  # and the arm tasks' columns


def test_score_by_start_angle_by_hand():
  # 30-degree bins from 0, angles modulo 360: -10 degrees falls in the last bin, 365 in the first
  angles = np.radians([5.0, 25.0, 40.0, -10.0, 365.0])
  edges, mean, count = diagnose.by_angle(angles, np.array([1.0, 0.0, 0.5, 1.0, 0.0]))
  assert edges[0] == 0 and edges[-1] == 360 and len(edges) == 13
  assert list(count) == [3, 1] + [0] * 9 + [1]
  np.testing.assert_allclose(mean[[0, 1, 11]], [1 / 3, 0.5, 1.0])
  assert np.isnan(mean[2:11]).all()


def test_arm_task_starts_map_the_object_from_above(tmp_path):
  from envs.robomimic import can
  env = can.Can()
  init = np.zeros((2, 10), np.float32)
  init[1, 7:10] = [0.05, -0.02, 1.0]
  # Can's initial state is an offset within bin 1; the map is the world x, y the object is placed at
  moved = (can.BIN1_2[0] + 0.05, can.BIN1_2[1] - 0.02)
  np.testing.assert_allclose(env.start_positions(init), [can.BIN1_2, moved], atol=1e-6)
  np.testing.assert_array_equal(env.start_angles(init), [0.0, 1.0])
  init = env.initial_states(6)
  results = {"max_reward": RESULTS["success"], "success": RESULTS["success"], "length": RESULTS["length"]}
  diagnose.write(tmp_path, env, np.arange(100000, 100006), init, results, None, 0, caption="test")
  img = cv2.imread(str(tmp_path / "starts.png"))
  assert img is not None and img.shape[1] > 2.5 * img.shape[0]  # histogram, map and angle panel in a row
