"""What an arm-task policy's gripper command does while the object is carried, split by success.

Robomimic's gripper action is binary in effect (the env moves the fingers by the command's sign,
``envs/robomimic/task.py``), and the demonstrations' commands are all +-1. A policy whose gripper channel
drifts toward 0 while it carries the object is undecided between holding and releasing; one that crosses
below 0 opens the fingers. Per episode of one evaluation (``ejax.evaluate``'s trace of every episode), over
its steps until done while the object is more than ``--lifted`` m above where it was after the first step:

  ``min_abs_grip``   the smallest |gripper command|
  ``weak_steps``     steps with |command| < 0.5
  ``open_steps``     steps with command < 0 (the fingers opening; a success's own release counts here too)
  ``first_weak_t``   the first such step with |command| < 0.5 (-1: none)
  ``first_carried_t`` the first carried step (-1: never lifted)
  ``grasp_x/y/z_m``  where the gripper holds the object: the end-effector site in the object's frame at the
                     first carried step (CPU MuJoCo kinematics of the recorded qpos; Square's handle runs
                     along +x from the ring, its centre at x = 0.054)
  ``first_tilt_t``   the first live step with the object tilted more than ``--tilt`` degrees from its start
                     orientation's vertical (-1: none; given the object's quaternions), to tell whether the
                     command weakened before the object turned in the grasp or after

and per outcome (success / failure) the count of episodes with any weak step, any open step, and the median
``min_abs_grip``.

  python benchmarks/gripper_while_carried.py --ckpt RUN --episodes 100 --noise-scale 0 --out grip.json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from envs.robomimic import task

WEAK = 0.5


def first(mask_TxN) -> np.ndarray:
  return np.where(mask_TxN.any(0), mask_TxN.argmax(0), -1)


def carried_grip(grip_TxN, object_z_TxN, length_N, lifted: float = 0.03, quat_TxNx4=None,
                 tilt: float = 30.0) -> dict[str, np.ndarray]:
  """Per episode, over its live steps (t < length) with the object above ``lifted`` m from its height at
  t = 0: the statistics of the module docstring (min_abs_grip is +inf where it was never lifted)."""
  grip, z = np.asarray(grip_TxN, np.float64), np.asarray(object_z_TxN, np.float64)
  live = np.arange(grip.shape[0])[:, None] < np.asarray(length_N)[None, :]
  up = live & (z - z[:1] > lifted)
  weak = up & (np.abs(grip) < WEAK)
  out = {"lifted_steps": up.sum(0), "min_abs_grip": np.where(up, np.abs(grip), np.inf).min(0),
         "weak_steps": weak.sum(0), "open_steps": (up & (grip < 0)).sum(0), "first_weak_t": first(weak),
         "first_carried_t": first(up)}
  if quat_TxNx4 is not None:
    turned = np.abs(task.tilt_deg(quat_TxNx4) - task.tilt_deg(np.asarray(quat_TxNx4)[:1])) > tilt
    out["first_tilt_t"] = first(live & turned)
  return out


def _order(per_episode: dict, sel, before) -> int:
  """Episodes (of ``sel``) with both a weak step and a tilt, in the order ``before(weak_t, tilt_t)``."""
  if "first_tilt_t" not in per_episode:
    return 0
  w, t = per_episode["first_weak_t"][sel], per_episode["first_tilt_t"][sel]
  both = (w >= 0) & (t >= 0)
  return int((both & before(w, t)).sum())


def by_outcome(per_episode: dict, success_N) -> dict:
  success_N = np.asarray(success_N) > 0.5
  out = {}
  for name, sel in (("success", success_N), ("failure", ~success_N)):
    finite = per_episode["min_abs_grip"][sel]
    finite = finite[np.isfinite(finite)]
    out[name] = {"episodes": int(sel.sum()),
                 "with_weak_steps": int((per_episode["weak_steps"][sel] > 0).sum()),
                 "with_open_steps": int((per_episode["open_steps"][sel] > 0).sum()),
                 "never_lifted": int((per_episode["lifted_steps"][sel] == 0).sum()),
                 "tilted": int((per_episode.get("first_tilt_t", np.full(sel.shape, -1))[sel] >= 0).sum()),
                 "weak_before_tilt": int(_order(per_episode, sel, lambda w, t: w < t)),
                 "tilt_before_weak": int(_order(per_episode, sel, lambda w, t: t <= w)),
                 "median_min_abs_grip": float(np.median(finite)) if finite.size else None}
    for k in ("grasp_x_m", "grasp_y_m", "grasp_z_m"):
      v = per_episode.get(k, np.full(sel.shape, np.nan))[sel]
      v = v[np.isfinite(v)]
      out[name][f"median_{k}"] = float(np.median(v)) if v.size else None
  return out


def grasp_in_object(env, qpos_TxNxQ, first_carried_N) -> np.ndarray:
  """(N, 3) end-effector site position in the object's frame at each episode's first carried step (NaN where
  never carried): MuJoCo's kinematics on the recorded qpos, on the host."""
  import mujoco
  t_N = np.asarray(first_carried_N)
  qpos_NxQ = np.asarray(qpos_TxNxQ)[np.maximum(t_N, 0), np.arange(t_N.size)]
  eef_Nx3, obj_Nx7 = env.eef_positions(qpos_NxQ), qpos_NxQ[:, env.OBJECT_QPOS]
  out = np.full((t_N.size, 3), np.nan)
  for n in np.flatnonzero(t_N >= 0):
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, obj_Nx7[n, 3:])
    out[n] = mat.reshape(3, 3).T @ (eef_Nx3[n] - obj_Nx7[n, :3])
  return out


def main(argv=None) -> int:
  from ejax import evaluate
  ap = evaluate.add_traced_run_args(argparse.ArgumentParser(description=__doc__.split("\n\n")[0]), 300)
  ap.add_argument("--lifted", type=float, default=0.03, help="m above the start that counts as carried")
  ap.add_argument("--tilt", type=float, default=30.0, help="degrees of tilt that count as turned")
  ap.add_argument("--out", type=pathlib.Path, required=True)
  args = ap.parse_args(argv)
  pol, params, rec, env = evaluate.load_run(args.ckpt, args.max_steps)
  if not hasattr(env, "OBJECT_QPOS"):
    print(f"error: {type(env).__name__} is not an arm task (envs/robomimic)", file=sys.stderr)
    return 2
  res, trace, length_N, timing, noise = evaluate.traced_run(pol, params, env, args.episodes, args.max_steps,
                                                            args.seed_start, args.noise_scale)
  obj_TxNx7 = trace["state"][:, :, env.OBJECT_QPOS]
  per = carried_grip(trace["action"][..., -1], obj_TxNx7[..., 2], length_N, args.lifted, obj_TxNx7[..., 3:],
                     args.tilt)
  grasp_Nx3 = grasp_in_object(env, trace["state"], per["first_carried_t"])
  per.update({f"grasp_{a}_m": grasp_Nx3[:, i] for i, a in enumerate("xyz")})
  summary = by_outcome(per, res["success"])
  doc = {"ckpt": args.ckpt, "step": rec["step"], "noise_scale": noise, "episodes": args.episodes,
         "max_steps": args.max_steps, "seed_start": args.seed_start, "lifted_m": args.lifted,
         "tilt_deg": args.tilt,
         "success": float(np.mean(res["success"])), "by_outcome": summary, **timing,
         "per_episode": {k: [float(x) if np.isfinite(x) else None for x in v] for k, v in per.items()}
         | {"success": [float(x) for x in res["success"]]}}
  args.out.write_text(json.dumps(doc, indent=1))
  print(json.dumps({"success_rate": doc["success"], **summary}, indent=1))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
