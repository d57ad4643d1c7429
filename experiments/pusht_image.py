"""PushT from pixels: two 96x96 frames + the agent position in, Energy Policy.

Diffusion Policy's image recipe: a ResNet-18 with GroupNorm and spatial-softmax keypoints trained from
scratch, shared by both frames, random 84x84 crops in training and the centre crop in evaluation; the
frames' features and the agent position form one token per observation step. Data: the recorded
frames (`img`) of DP's 206 human demonstrations, 90 of them for training (DP's split). Evaluation renders
the frames inside the graph (`envs/pusht/raster.py`, env `pusht_image`), so rendering, encoder, policy
and physics of every episode run in one compiled program.

    python -m ejax.train --exp pusht_image
    python -m ejax.train --exp pusht_image:smoke    # a tiny ResNet, seconds on a CPU; what the tests run

Result: recorded in benchmarks/RESULTS.md once measured on the GPU (issue 7).
"""

from __future__ import annotations

import ml_collections

from experiments import pusht

VARIANTS = pusht.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  cfg = pusht.get_config(variant)
  cfg.data.image_key = "img"
  cfg.data.obs_keys = ("state[0:2]",)   # the agent position beside the frames
  cfg.model.image_crop = (84, 84)
  cfg.eval.env = "pusht_image"
  cfg.eval.image_key = "pixels"
  if variant == "smoke":
    cfg.model.image_stages = ((8, 1), (16, 2))
    cfg.model.image_features = 16
    cfg.model.image_keypoints = 8
    cfg.train.batch_size = 8
    cfg.train.num_steps = 10
    cfg.train.log_every = 5
    cfg.train.ckpt_every = 10
    cfg.train.val_every = 10
    cfg.eval.num_envs = 2
    cfg.eval.max_steps = 16
    cfg.eval.record_episodes = 1
    return cfg
  cfg.train.batch_size = 256            # DP: 64; the frames' gather and the ResNet dominate a step
  # lr 3e-4 for 150 epochs (12,450 steps), evaluated every 25: 0.873 (95% CI 0.857-0.889) at its end, best 3
  # 0.869, on an H100 (0d59397); lr 1e-4 for 300 epochs scored 0.830 (best 3 0.845) and for 150 epochs 0.807
  # (H200, benchmarks/RESULTS.md "Image-based PushT at lr 3e-4")
  cfg.train.num_epochs = 150
  cfg.optim.lr = 3e-4
  cfg.eval.every_epochs = 25
  cfg.eval.num_envs = 1000
  return cfg
