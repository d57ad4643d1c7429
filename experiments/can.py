"""robomimic Can (PickPlaceCan, MJX port in envs/robomimic/can.py) from low-dim observations, Energy Policy.

    python -m ejax.data.generate --task can --num 200 --out ~/.cache/ejax/data/can_mjx_200.hdf5
    python -m ejax.train --exp can         # the policy RESULTS.md measured
    python -m ejax.train --exp can:abs     # the same on absolute actions (CPU seeds 0, 1: 0.984, 0.472)
    python -m ejax.train --exp can:smoke

Same settings as experiments/lift.py (robomimic low-dim keys; `object` is 14-D here), evaluated on the
MJX Can for 400 steps. Result (benchmarks/RESULTS.md): the default, trained and evaluated on a
2-core CPU, succeeds in 0.993 of 1,000 episodes; trained and evaluated on an H200, 0.980 (seed 0). Four
seeds trained there in one graph score 0.970, 0.868, 0.981, 0.798 on the same 1,000 episodes (mean 0.904):
on deltas Can depends on its seed, as Square did before its default moved to absolute actions, and on
absolute actions too (seed 1 on the CPU: 0.472, most failures setting the can down in its quadrant but
leaving the gripper within robosuite's 0.0424 m of it; benchmarks/can_release.py). On demonstrations that
run 10 steps past their first success (`python -m ejax.data.generate ... --post-success-steps 10`) that
seed scores 0.996 on 250 CPU episodes.
"""

from __future__ import annotations

import ml_collections

from experiments import lift

VARIANTS = lift.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  return lift.robomimic_config("can", variant)
