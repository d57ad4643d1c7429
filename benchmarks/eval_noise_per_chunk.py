"""`python -m ejax.evaluate` with the energy head's noise drawn once per chunk at inference.

The checkpoints' policies get ``noise_per_step=False`` (one draw per sample shared by the chunk's steps, as
``model.noise_per_step=False`` trains) whatever they were trained with; every other argument is
ejax.evaluate's:

    python benchmarks/eval_noise_per_chunk.py --ckpt RUN --episodes 250 --noise-scale 0.5 1 --out FILE

On the CPU Square policy trained with per-step noise this costs most of its success (RESULTS.md, "Robomimic
on the CPU: the head's noise"), so it answers "is a coherent chunk better", not a setting to use.
"""

from __future__ import annotations

import dataclasses
import sys

from ejax import evaluate
from ejax import policy as policy_lib

_load = policy_lib.load


def load_per_chunk(*args, **kwargs):
  pol, params, record = _load(*args, **kwargs)
  return dataclasses.replace(pol, net=pol.net.clone(noise_per_step=False)), params, record


def main(argv=None) -> int:
  policy_lib.load = load_per_chunk  # what ejax.evaluate.main loads its checkpoints with
  try:
    return evaluate.main(argv)
  finally:
    policy_lib.load = _load


if __name__ == "__main__":
  sys.exit(main(sys.argv[1:]))
