"""The multimodality probe: energy-score training samples both modes, MSE collapses between them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax import config, toy_data, train
from ejax.data import normalize
from ejax.model import policy_net


def _train_and_sample(tmp_path, head, steps):
  cfg = config.apply_overrides(config.load("bimodal"), [f"model.head={head}", f"train.num_steps={steps}"])
  tr, state = train.train(cfg, tmp_path / head, progress=False)
  sample = policy_net.make_sampler(tr.net, cfg.model.noise_dist)
  act = sample(train.eval_params(cfg, state), jnp.zeros((2000, 2, cfg.data.obs_dim)), jax.random.key(7), 1)[0]
  return cfg, normalize.unnormalize(np.asarray(act), tr.stats["action"])


@pytest.mark.slow
def test_energy_samples_both_modes_and_mse_collapses(tmp_path):
  cfg, energy_NxHx2 = _train_and_sample(tmp_path, "energy", 600)
  p = cfg.data.mode_prob
  mode_NxH, dist_NxH = toy_data.classify_steps(energy_NxHx2)
  frac_mode0_H = (mode_NxH == 0).mean(0)
  assert np.all(np.abs(frac_mode0_H - p) < 0.10), frac_mode0_H        # each mode within 10 points
  assert (dist_NxH < 0.1).mean() > 0.8, np.median(dist_NxH)          # and samples sit on the modes

  _, mse_NxHx2 = _train_and_sample(tmp_path, "mse", 300)
  _, mse_dist_NxH = toy_data.classify_steps(mse_NxHx2)
  assert (mse_dist_NxH < 0.1).mean() < 0.05                           # on neither mode
  modes_2xHx2 = toy_data.mode_chunks(cfg.data.horizon)
  mean_Hx2 = p * modes_2xHx2[0] + (1 - p) * modes_2xHx2[1]
  np.testing.assert_allclose(mse_NxHx2.mean(0), mean_Hx2, atol=0.08)  # but at the weighted average
