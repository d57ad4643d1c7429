"""How far from singular the experts' demonstrations keep the arm (issue 9): per recorded state, the
condition numbers of the OSC's inverse task inertias J M^-1 J^T (position 3x3, orientation 3x3, full 6x6)
and the 6x7 Jacobian's smallest singular value, from CPU MuJoCo in float64.

`osc.task_inertia` drops eigenvalues below 10 n eps (float32) of the largest, i.e. cuts at a condition
number of ~1.4e5 for the 6x6 matrix; this shows the demonstrations never come near it.

    python benchmarks/osc_conditioning.py --task square --hdf5 square200.hdf5 [--demos 50 --every 2]
"""

from __future__ import annotations

import argparse
import json

import h5py
import mujoco
import numpy as np

from envs import registry


def conditioning(env, states_TxS: np.ndarray) -> np.ndarray:
  """(T, 1 + nq + nv) robomimic `states` rows -> (T, 4): cond of the pos, ori, full inverse task
  inertias and the Jacobian's smallest singular value."""
  m = env.mj_model
  d = mujoco.MjData(m)
  out = []
  for s in states_TxS:
    d.qpos[:] = s[1:1 + m.nq]
    d.qvel[:] = s[1 + m.nq:1 + m.nq + m.nv]
    mujoco.mj_forward(m, d)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, env.eef_site)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    jac_6x7 = np.vstack([jacp[:, :7], jacr[:, :7]])
    mass_inv = np.linalg.inv(mass[:7, :7])
    conds = [np.linalg.cond(j @ mass_inv @ j.T) for j in (jac_6x7[:3], jac_6x7[3:], jac_6x7)]
    out.append(conds + [np.linalg.svd(jac_6x7, compute_uv=False).min()])
  return np.array(out)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--task", required=True)
  p.add_argument("--hdf5", required=True, help="generated demonstrations (python -m ejax.data.generate)")
  p.add_argument("--demos", type=int, default=50, help="the first N demonstrations")
  p.add_argument("--every", type=int, default=2, help="every k-th state of each")
  args = p.parse_args(argv)
  env = registry.make(args.task, max_steps=400)
  with h5py.File(args.hdf5, "r") as f:
    names = sorted(f["data"].keys(), key=lambda k: int(k.split("_")[-1]))[:args.demos]
    rows = np.concatenate([conditioning(env, f["data"][k]["states"][::args.every]) for k in names])
  pct = {q: np.percentile(rows, q, axis=0) for q in (50, 99, 100)}
  summary = {"task": args.task, "hdf5": args.hdf5, "demos": len(names), "states": len(rows),
             **{f"cond_{name}": {f"p{q}": float(v[i]) for q, v in pct.items()}
                for i, name in enumerate(("pos", "ori", "full"))},
             "jac_min_singular_value": {"min": float(rows[:, 3].min()),
                                        **{f"p{q}": float(np.percentile(rows[:, 3], q)) for q in (1, 50)}}}
  print(json.dumps(summary, indent=2))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
