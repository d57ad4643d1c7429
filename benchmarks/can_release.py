"""Where a Can policy's failures end: is the can in its quadrant of bin2, and did the gripper let go of it?

robosuite's Can success (``envs/robomimic/can.py``) needs both the can's centre inside its quadrant of bin2
and the end effector more than 0.0424 m from it (r_reach = 1 - tanh(10 d) < 0.6): a can set down in the
right place with the gripper still around it does not count. Per episode of one evaluation (the
evaluator's trace of every episode; end = its last live step):

  ``in_quadrant_ever``      the can's centre inside the target box at any live step
  ``in_quadrant_end``       ... at the end
  ``first_in_quadrant_t``   the first live step it is (-1: never)
  ``eef_can_end_m``         the end effector's distance to the can at the end (CPU MuJoCo kinematics of the
                            recorded qpos)
  ``grip_end``              the gripper command at the end (+1 close, -1 open)

and per outcome the counts of episodes with the can in the quadrant at the end, with it there but the
gripper within the release distance, and the medians.

  python benchmarks/can_release.py --ckpt RUN --episodes 100 --max-steps 400 --out release.json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from envs.robomimic import can, task


def in_quadrant(pos_Tx3) -> np.ndarray:
  """(..., 3) can centres -> (...) inside can.TARGET_LO_3 / TARGET_HI_3 (robosuite's quadrant test)."""
  pos = np.asarray(pos_Tx3, np.float64)
  return np.all((pos > np.array(can.TARGET_LO_3)) & (pos < np.array(can.TARGET_HI_3)), -1)


def release_stats(can_pos_TxNx3, eef_end_Nx3, grip_TxN, length_N) -> dict[str, np.ndarray]:
  """Per episode: the module docstring's fields from the can's trace, the end effector at each episode's
  last live step (t = length - 1) and the gripper command trace."""
  pos, length = np.asarray(can_pos_TxNx3, np.float64), np.asarray(length_N)
  live = np.arange(pos.shape[0])[:, None] < length[None, :]
  inq = in_quadrant(pos) & live
  return {"in_quadrant_ever": inq.any(0), "in_quadrant_end": task.at_end(inq, length),
          "first_in_quadrant_t": np.where(inq.any(0), inq.argmax(0), -1),
          "eef_can_end_m": np.linalg.norm(np.asarray(eef_end_Nx3) - task.at_end(pos, length), axis=-1),
          "grip_end": task.at_end(grip_TxN, length)}


def by_outcome(per: dict, success_N) -> dict:
  success = np.asarray(success_N) > 0.5
  out = {}
  for name, sel in (("success", success), ("failure", ~success)):
    held = per["in_quadrant_end"] & (per["eef_can_end_m"] <= can.RELEASE_DIST)
    out[name] = {"episodes": int(sel.sum()),
                 "in_quadrant_ever": int(per["in_quadrant_ever"][sel].sum()),
                 "in_quadrant_end": int(per["in_quadrant_end"][sel].sum()),
                 "in_quadrant_end_eef_within_release": int(held[sel].sum()),
                 "gripper_open_end": int((per["grip_end"][sel] < 0).sum()),
                 "median_eef_can_end_m": float(np.median(per["eef_can_end_m"][sel])) if sel.any() else None}
  return out


def main(argv=None) -> int:
  from ejax import evaluate
  ap = evaluate.add_traced_run_args(argparse.ArgumentParser(description=__doc__.split("\n\n")[0]), 400)
  ap.add_argument("--out", type=pathlib.Path, required=True)
  args = ap.parse_args(argv)
  pol, params, rec, env = evaluate.load_run(args.ckpt, args.max_steps)
  if not isinstance(env, can.Can):
    print(f"error: {args.ckpt} evaluates in {type(env).__name__}, not the Can task", file=sys.stderr)
    return 2
  res, trace, length_N, timing, noise = evaluate.traced_run(pol, params, env, args.episodes, args.max_steps,
                                                            args.seed_start, args.noise_scale)
  qpos = np.asarray(trace["state"])
  per = release_stats(qpos[:, :, can.CAN_QPOS][..., :3], env.eef_positions(task.at_end(qpos, length_N)),
                      trace["action"][..., -1], length_N)
  summary = by_outcome(per, res["success"])
  doc = {"ckpt": args.ckpt, "step": rec["step"], "noise_scale": noise, "episodes": args.episodes,
         "max_steps": args.max_steps, "seed_start": args.seed_start, "release_dist_m": can.RELEASE_DIST,
         "success": float(np.mean(res["success"])), "by_outcome": summary, **timing,
         "per_episode": {k: [float(x) for x in v] for k, v in per.items()}
         | {"success": [float(x) for x in res["success"]], "length": [int(x) for x in length_N]}}
  args.out.write_text(json.dumps(doc, indent=1))
  print(json.dumps({"success_rate": doc["success"], **summary}, indent=1))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
