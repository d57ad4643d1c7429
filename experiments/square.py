"""robomimic Square (NutAssemblySquare, MJX port in envs/robomimic/square.py) from low-dim observations,
Energy Policy, on absolute actions by default.

    python -m ejax.data.generate --task square --num 200 --out ~/.cache/ejax/data/square_mjx_200.hdf5
    python -m ejax.train --exp square        # the policy RESULTS.md measured, on absolute actions
    python -m ejax.train --exp square:delta  # the same on robomimic's 7-D deltas (default until 2026-12-20)
    python -m ejax.train --exp square:smoke

Same settings as experiments/lift.py (robomimic low-dim keys; `object` is the nut's 14-D pose and its pose
in the eef frame), evaluated on the MJX Square for 400 steps. Unlike Lift's (as Can's), the default trains on
the generated files' `actions_abs` (the 10-D goal pose each delta set, Diffusion Policy's abs_action) and
evaluates in `square_abs` at the head's trained noise 1, because on deltas the policy depends on its seed.
Result (benchmarks/RESULTS.md), four seeds trained in one graph on an H200 and evaluated on the same 1,000
episodes of 400 steps: absolute actions 0.974, 0.969, 0.977, 0.974 (mean 0.973); deltas (at noise 0)
0.929, 0.767, 0.782, 0.657 (mean 0.784; on a 2-core CPU 0.921, 0.681, 0.917, 0.912). On the CPU the
absolute policy's seeds 0 and 1 scored 0.992 and 0.986. On demonstrations that run 10 steps past their first
success (the generator's default since 2026-12-20) the four absolute seeds scored 0.979, 0.970, 0.979, 0.963.
"""

from __future__ import annotations

import ml_collections

from experiments import lift

VARIANTS = lift.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  return lift.robomimic_config("square", variant, actions="abs")
