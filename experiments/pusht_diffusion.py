"""PushT from low-dimensional state, the Diffusion Policy baseline head on the Energy Policy backbone.

The pusht config with ``model.head=diffusion``: the same transformer produces z_1..z_H once per
observation; a per-step epsilon denoiser (adaLN-Zero MLP of the energy head's size, conditioned on
z_t and the timestep) is trained with DP's DDPM loss (100 timesteps, squaredcos_cap_v2, epsilon
prediction, clip_sample) and sampled with DDIM-10 by default, DDPM-100 (DP's PushT setting) by switch:

    python -m ejax.train --exp pusht_diffusion
    python -m ejax.train --exp pusht_diffusion --set model.inference=ddpm --set model.inference_steps=100
    python -m ejax.train --exp pusht_diffusion:smoke      # seconds on a CPU

The sampler holds no parameters, so one trained checkpoint serves both: rebuild the policy's net with
``pol.net.clone(inference="ddpm", inference_steps=100)``.

``--set model.diffusion_denoiser=backbone`` is Diffusion Policy's own transformer recipe instead: no head,
the noisy chunk and the timestep enter the action tokens and the whole transformer predicts the noise, so
sampling runs the transformer at every denoising step (the comparison the paper's speed-ups are against).

Result: recorded in benchmarks/RESULTS.md once measured on the GPU (issue 6).
"""

from __future__ import annotations

import ml_collections

from experiments import pusht

VARIANTS = pusht.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  cfg = pusht.get_config(variant)
  cfg.model.head = "diffusion"
  cfg.model.diffusion_steps = 100
  cfg.model.inference = "ddim"
  cfg.model.inference_steps = 10
  if variant == "smoke":
    cfg.model.inference_steps = 4  # the smoke evaluation only checks the loop runs
  return cfg
