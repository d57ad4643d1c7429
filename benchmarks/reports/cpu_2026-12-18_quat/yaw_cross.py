"""Does an episode's Square nut turn through yaw 180 degrees, and does it fail then?  (benchmarks/RESULTS.md,
"Quaternion observations", the eighth session of 2026-12-18.)

Evaluates a checkpoint on N test seeds (100000...) for 300 steps at one noise scale, recording every step,
and counts the episodes in which the nut's yaw passes 180 degrees while the episode is live: its free-joint
quaternion, made w >= 0, changes sign between two steps (w passes 0, a half turn from yaw 0). MuJoCo's own
quaternion is continuous there, so this is a physical event (the handle swinging past the arm's base), not
an observation discontinuity.

  python benchmarks/reports/cpu_2026-12-18_quat/yaw_cross.py RUN NOISE N OUT.json
"""
import json
import sys

import jax
import numpy as np

from ejax import evaluate, record


def crossed_180(q_wxyz_TxNx4: np.ndarray, length_N: np.ndarray) -> np.ndarray:
  q = q_wxyz_TxNx4 * np.where(q_wxyz_TxNx4[..., :1] < 0, -1, 1)
  dot_TxN = np.sum(q[1:] * q[:-1], -1)
  live_TxN = np.arange(len(dot_TxN))[:, None] < (length_N[None] - 1)
  return ((dot_TxN < 0) & live_TxN).any(0)


def main(ckpt: str, noise: float, n: int, out: str) -> None:
  pol, params, _, env = evaluate.load_run(ckpt, 300)
  params_1 = jax.tree.map(lambda x: x[None], params)
  res, trace, _ = evaluate.evaluate_params(pol, env, params_1, n, jax.random.PRNGKey(0), 300, 100000,
                                           record=n, noise_scale_K=[noise])
  success_N = np.asarray(res[0]["success"]) > 0
  q_TxNx4 = np.asarray(trace["state"][:, :, env.OBJECT_QPOS][..., 3:], np.float64)
  cross_N = crossed_180(q_TxNx4, record.episode_lengths(trace["done"]))
  yaw0_N = np.degrees(2 * np.arctan2(q_TxNx4[0, :, 3], q_TxNx4[0, :, 0])) % 360
  doc = {"ckpt": ckpt, "noise_scale": noise, "episodes": n, "success": float(success_N.mean()),
         "crossed": int(cross_N.sum()), "crossed_failed": int((cross_N & ~success_N).sum()),
         "not_crossed": int((~cross_N).sum()), "not_crossed_failed": int((~cross_N & ~success_N).sum()),
         "per_episode": {"success": success_N.tolist(), "crossed_180": cross_N.tolist(),
                         "start_yaw_deg": yaw0_N.round(2).tolist()}}
  json.dump(doc, open(out, "w"), indent=1)
  print(json.dumps({k: v for k, v in doc.items() if k != "per_episode"}))


if __name__ == "__main__":
  main(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
