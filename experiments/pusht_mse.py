"""PushT from low-dimensional state, the MSE regression baseline: the pusht config with ``model.head=mse``.

Same data, backbone, head size, optimiser, schedule and evaluation as ``experiments/pusht.py``; only the
head (a deterministic MLP on z_t) and the loss (MSE) differ.

    python -m ejax.train --exp pusht_mse
    python -m ejax.train --exp pusht_mse:smoke      # seconds on a CPU

Result: recorded in benchmarks/RESULTS.md once measured on the GPU (issue 6).
"""

from __future__ import annotations

import ml_collections

from experiments import pusht

VARIANTS = pusht.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  cfg = pusht.get_config(variant)
  cfg.model.head = "mse"
  return cfg
