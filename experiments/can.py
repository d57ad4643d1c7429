"""robomimic Can (PickPlaceCan, MJX port in envs/robomimic/can.py) from low-dim observations, Energy Policy,
on absolute actions by default.

    python -m ejax.data.generate --task can --num 200 --out ~/.cache/ejax/data/can_mjx_200.hdf5
    python -m ejax.train --exp can         # the policy RESULTS.md measured, on absolute actions
    python -m ejax.train --exp can:delta   # the same on robomimic's 7-D deltas (default until 2026-12-20)
    python -m ejax.train --exp can:smoke

Same settings as experiments/lift.py (robomimic low-dim keys; `object` is 14-D here), evaluated on the
MJX Can for 400 steps. As Square's, the default trains on the generated files' `actions_abs` (the 10-D goal
pose each delta set) and evaluates in `can_abs` at the head's trained noise 1, because on deltas the policy
depends on its seed. Result (benchmarks/RESULTS.md), four seeds trained in one graph on an H200 on
demonstrations that run 10 steps past their first success (the generator's default since 2026-12-20) and
evaluated on the same 1,000 episodes of 400 steps: absolute actions 0.977, 0.984, 0.984, 0.986 (mean 0.983);
deltas (at noise 0) 0.978, 0.776, 0.988, 0.955 (mean 0.924). On demonstrations cut at the first success the
delta seeds scored 0.970, 0.868, 0.981, 0.798, and on the CPU the absolute seed 1 0.472, most failures
setting the can down in its quadrant but leaving the gripper within robosuite's 0.0424 m of it
(benchmarks/can_release.py); a file made before 2026-12-20 is such a cut one: make it again.
"""

from __future__ import annotations

import ml_collections

from experiments import lift

VARIANTS = lift.VARIANTS


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  return lift.robomimic_config("can", variant, actions="abs")
