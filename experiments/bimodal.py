"""Synthetic two-mode chunks: the multimodality probe.

For every observation the demonstrated chunk goes either up-right (probability p) or down-left, a
straight line of H 2-D actions. A model trained with the energy score should sample both modes in the
data's proportions; the MSE baseline predicts their average, a chunk no demonstration contains.

    python -m ejax.train --exp bimodal
    python -m ejax.train --exp bimodal --set model.head=mse

Result (CPU, 600 steps, ~30 s): energy samples land on a mode at every step (median distance < 0.01)
in the data's 30/70 proportion to within a few points; MSE predicts the 30/70 average, on neither
mode. With the paper's one noise draw per step only ~26% of sampled chunks stay on one mode (independent
steps: 25%); with ``--set model.noise_per_step=False`` ~98% do (benchmarks/chunk_coherence.py). Asserted in
tests/test_multimodal.py.
"""

from __future__ import annotations

import ml_collections

from experiments import _base

VARIANTS = ("default", "smoke")


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  cfg = _base.base_config()
  cfg.data.format = "synthetic_bimodal"
  cfg.data.horizon = 4
  cfg.data.n_action_steps = 2
  cfg.data.obs_keys = ("obs",)
  with cfg.unlocked():
    cfg.data.num_windows = 4096
    cfg.data.mode_prob = 0.3
    cfg.data.obs_dim = 3
  cfg.model.width = 32
  cfg.model.depth = 1
  cfg.model.num_heads = 2
  cfg.model.head_width = 64
  cfg.model.head_depth = 2
  cfg.model.noise_dim = 16
  cfg.optim.lr = 3e-3
  cfg.optim.warmup_steps = 50
  cfg.optim.weight_decay = 0.0
  cfg.train.batch_size = 256
  cfg.train.num_steps = 600
  cfg.train.steps_per_call = 50
  cfg.train.log_every = 50
  cfg.train.ckpt_every = 600
  cfg.train.val_every = 300
  if variant == "smoke":
    cfg.train.batch_size = 64
    cfg.train.num_steps = 20
    cfg.train.steps_per_call = 5
    cfg.train.log_every = 5
    cfg.train.ckpt_every = 10
    cfg.train.val_every = 10
  return cfg
