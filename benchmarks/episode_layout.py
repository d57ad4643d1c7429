"""Whether an episode's result depends on how many episodes are evaluated beside it.

``ejax.evaluate`` runs every episode of a call in one batch. An episode's inputs do not depend on the
batch: its initial state is its test seed's, and the policy's noise for its chunk is the same draw at
any batch size when one chunk is drawn per re-plan and the batch runs whole (JAX's counter-based random
bits, the episode the leading axis; the arm tasks on CPU run more than ``EPISODE_CHUNK_CPU`` episodes in
chunks, each with its own key). Its floating point may: a matrix product or a solver's reduction over a
batch of 10 can round differently from one over 100, and contact-rich dynamics grow a 1e-7 difference
into another grasp. This script evaluates the first ``--small`` episodes twice, alone and as the first
of ``--large`` (one graph each, every episode recorded), and writes per episode and in total:

  ``results_equal``       every per-episode result (success, score, length, ...) bit for bit equal
  ``results_diff``        per result, the largest |difference| (the totals: over the episodes)
  ``success_flips``       episodes whose success differs between the two batches
  ``first_action_diff``   the largest |difference| of the first executed action: the same observations
                          (the reset states) through the policy at the two batch sizes
  ``state_diff_max``      the largest |difference| of the recorded state over the episode's steps
  ``first_diverged_t``    the first step whose recorded state differs by more than ``--tol`` (-1: never)

  python benchmarks/episode_layout.py --ckpt RUN --small 10 --large 100 --max-steps 300 --out layout.json

To look at one episode of a large evaluation, record it in that evaluation (``ejax.evaluate --diagnose``
records every episode in the graph that scored it) rather than re-running its seed alone.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import jax
import numpy as np


def compare(small: tuple[dict, dict], large: tuple[dict, dict], tol: float) -> list[dict]:
  """Per episode of the small batch: its (results, trace) against the first episodes of the large one's.
  Traces are ``ejax.evaluate``'s (``state``: (T, N, D), ``action``: (T, N, A))."""
  (res_s, tr_s), (res_l, tr_l) = small, large
  t, n = tr_s["state"].shape[:2]
  d_TxN = np.abs(tr_s["state"] - tr_l["state"][:, :n]).reshape(t, n, -1).max(-1)
  a_N = np.abs(tr_s["action"][0] - tr_l["action"][0, :n]).max(-1)
  over_TxN = d_TxN > tol
  diverged_N = np.where(over_TxN.any(0), over_TxN.argmax(0), -1)
  diff = {k: np.abs(np.asarray(v, np.float64) - res_l[k][:n]).reshape(n, -1).max(-1)
          for k, v in res_s.items()}
  equal_N = np.all([d == 0 for d in diff.values()], axis=0)  # NaN on either side: not equal
  return [{"episode": i, "results_equal": bool(equal_N[i]),
           "results_diff": {k: float(v[i]) for k, v in diff.items()},
           "success_small": float(res_s["success"][i]), "success_large": float(res_l["success"][i]),
           "first_action_diff": float(a_N[i]), "state_diff_max": float(d_TxN[:, i].max()),
           "first_diverged_t": int(diverged_N[i])} for i in range(n)]


def totals(rows: list[dict]) -> dict:
  return {"episodes": len(rows), "results_equal": sum(r["results_equal"] for r in rows),
          "results_diff": {k: max(r["results_diff"][k] for r in rows) for k in rows[0]["results_diff"]},
          "success_flips": sum(r["success_small"] != r["success_large"] for r in rows),
          "first_action_diff_max": max(r["first_action_diff"] for r in rows),
          "state_diff_max": max(r["state_diff_max"] for r in rows),
          "diverged": sum(r["first_diverged_t"] >= 0 for r in rows)}


def main(argv=None) -> int:
  from ejax import evaluate, report
  argv = sys.argv[1:] if argv is None else argv
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--ckpt", required=True)
  ap.add_argument("--small", type=int, default=10)
  ap.add_argument("--large", type=int, default=100)
  ap.add_argument("--max-steps", type=int, default=None, help="default: the config's eval.max_steps")
  ap.add_argument("--noise-scale", type=float, default=None, help="default: the checkpoint's")
  ap.add_argument("--seed-start", type=int, default=100000)
  ap.add_argument("--tol", type=float, default=1e-3, help="state difference that counts as diverged")
  ap.add_argument("--out", type=pathlib.Path, required=True)
  started = report.git_commit()  # the commit this run started from
  args = ap.parse_args(argv)
  if not 0 < args.small < args.large:
    print(f"error: need 0 < --small < --large, got {args.small} and {args.large}", file=sys.stderr)
    return 2
  pol, params, rec, env = evaluate.load_run(args.ckpt, args.max_steps)
  max_steps = args.max_steps or rec["config"]["eval"]["max_steps"]
  noise = pol.noise_scale if args.noise_scale is None else args.noise_scale
  runs = []
  for n in (args.small, args.large):
    res, trace, _ = evaluate.evaluate_params(
        pol, env, jax.tree.map(lambda x: x[None], params), n, jax.random.key(0), max_steps, args.seed_start,
        record=n, noise_scale_K=[noise])
    runs.append((res[0], trace))
  rows = compare(runs[0], runs[1], args.tol)
  report.write_benchmark(str(args.out), rows, "benchmarks/episode_layout.py", argv, commit=started,
                         ckpt=args.ckpt, step=rec["step"], noise_scale=noise, max_steps=max_steps,
                         small=args.small, large=args.large, tol=args.tol, totals=totals(rows))
  print(totals(rows))
  return 0


if __name__ == "__main__":
  sys.exit(main())
