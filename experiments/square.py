"""robomimic Square (NutAssemblySquare, MJX port in envs/robomimic/square.py) from low-dim observations,
Energy Policy.

    python -m ejax.data.generate --task square --num 200 --out ~/.cache/ejax/data/square_mjx_200.hdf5
    python -m ejax.train --exp square      # the policy RESULTS.md measured
    python -m ejax.train --exp square:abs  # the same on absolute actions (0.992, seed 1 0.986; 1,000 CPU eps)
    python -m ejax.train --exp square:smoke

Same settings as experiments/lift.py (robomimic low-dim keys; `object` is the nut's 14-D pose and its pose
in the eef frame), evaluated on the MJX Square for 400 steps. Result (benchmarks/RESULTS.md): the default,
trained and evaluated on a 2-core CPU, succeeds in 0.935 of 1,000 episodes (seed 0; 0.921 when trained
again, seeds 1-3 0.681, 0.917, 0.912: one seed's figure is not the policy's); seed 0 trained and evaluated on
an H200 on demonstrations generated there, 0.817.
"""

from __future__ import annotations

import ml_collections

from experiments import lift

VARIANTS = lift.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  return lift.robomimic_config("square", variant)
