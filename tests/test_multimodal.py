"""The multimodality probe: energy-score training samples both modes, MSE collapses between them; with one
noise draw per step a chunk's steps mix modes, with one draw per chunk the chunk commits to one."""

import jax
import numpy as np
import pytest
from conftest import OPTIMISED

from ejax import config, probe, toy_data, train


def _train_and_sample(tmp_path, head, steps, overrides=()):
  cfg = config.apply_overrides(config.load("bimodal"),
                               [f"model.head={head}", f"train.num_steps={steps}", *overrides])
  # hundreds of steps: optimised code trains them faster than the suite's fast-compile flags (82 vs 130 s)
  tr, state = train.train(cfg, tmp_path / f"{head}{len(overrides)}", progress=False,
                          compiler_options=OPTIMISED)
  return cfg, probe.toy_chunks(tr, cfg, train.eval_params(cfg, state), 2000, jax.random.key(7))


@pytest.mark.slow
def test_energy_samples_both_modes_and_mse_collapses(tmp_path):
  cfg, energy_NxHx2 = _train_and_sample(tmp_path, "energy", 600)
  p = cfg.data.mode_prob
  mode_NxH, dist_NxH = toy_data.classify_steps(energy_NxHx2)
  frac_mode0_H = (mode_NxH == 0).mean(0)
  assert np.all(np.abs(frac_mode0_H - p) < 0.10), frac_mode0_H        # each mode within 10 points
  assert (dist_NxH < 0.1).mean() > 0.8, np.median(dist_NxH)          # and samples sit on the modes
  # one noise draw per step: the steps of a chunk are independent given the observation, so a chunk stays
  # on one mode about as often as H independent draws would (p^H + (1-p)^H = 0.25 for H = 4)
  assert toy_data.single_mode_fraction(mode_NxH) < 0.45, toy_data.single_mode_fraction(mode_NxH)

  _, mse_NxHx2 = _train_and_sample(tmp_path, "mse", 300)
  _, mse_dist_NxH = toy_data.classify_steps(mse_NxHx2)
  assert (mse_dist_NxH < 0.1).mean() < 0.05                           # on neither mode
  modes_2xHx2 = toy_data.mode_chunks(cfg.data.horizon)
  mean_Hx2 = p * modes_2xHx2[0] + (1 - p) * modes_2xHx2[1]
  np.testing.assert_allclose(mse_NxHx2.mean(0), mean_Hx2, atol=0.08)  # but at the weighted average


@pytest.mark.slow
def test_one_noise_draw_per_chunk_keeps_each_chunk_on_one_mode(tmp_path):
  """``model.noise_per_step=False``: the whole chunk follows one draw, so it commits to one mode, in the
  data's proportion (per-step noise mixes modes within 3 chunks in 4, above)."""
  cfg, chunks_NxHx2 = _train_and_sample(tmp_path, "energy", 600, ["model.noise_per_step=False"])
  mode_NxH, dist_NxH = toy_data.classify_steps(chunks_NxHx2)
  assert toy_data.single_mode_fraction(mode_NxH) > 0.9, toy_data.single_mode_fraction(mode_NxH)
  assert abs((mode_NxH[:, 0] == 0).mean() - cfg.data.mode_prob) < 0.10
  assert (dist_NxH < 0.1).mean() > 0.75, np.median(dist_NxH)
