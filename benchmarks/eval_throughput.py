"""Closed-loop evaluation throughput: PushT episodes x 300 steps with the policy in the loop, one graph.

    python benchmarks/eval_throughput.py [--episodes 1000 10000] [--set KEY=VALUE] [--out FILE]
    python benchmarks/eval_throughput.py --exp pusht_image     # rendering + ResNet + policy + physics

The same rollout as ``ejax.evaluate`` (re-plan every 8 steps, To = 2, H = 16), with random policy weights
(the cost does not depend on them) and the DP test seeds. Reports compile time and wall time after
compile (median of ``--repeats``), episodes/s and env steps/s.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax import config, evaluate, policy, report


def parse_args(argv=None) -> argparse.Namespace:
  p = argparse.ArgumentParser()
  p.add_argument("--exp", default="pusht")
  p.add_argument("--set", dest="overrides", action="append", default=[])
  p.add_argument("--episodes", type=int, nargs="+", default=[1000, 10000])
  p.add_argument("--repeats", type=int, default=3)
  p.add_argument("--out", default="benchmarks/results/eval_throughput.json")
  return p.parse_args(argv)


def main(argv=None) -> int:
  started = report.git_commit()  # the commit this run started from
  args = parse_args(argv)
  cfg = config.apply_overrides(config.load(args.exp), args.overrides)
  env = evaluate.make_env(cfg)  # pusht_image: frames rendered in the graph, the ResNet in the loop
  pol, params = policy.untrained(cfg, env, jax.random.key(0))
  rollout = evaluate.make_rollout(env, evaluate.policy_act_fn(pol), pol.obs_vector, pol.obs_horizon,
                                  pol.n_action_steps, cfg.eval.max_steps)
  rows = []
  for n in args.episodes:
    init = jnp.asarray(evaluate.initial_states(n, cfg.eval.seed_start))
    t0 = time.perf_counter()
    jitted = jax.jit(rollout, compiler_options=env.compiler_options)
    fn = jitted.lower(params, init, jax.random.key(1)).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for r in range(args.repeats):
      t0 = time.perf_counter()
      results, _ = jax.block_until_ready(fn(params, init, jax.random.key(r)))
      times.append(time.perf_counter() - t0)
    wall = float(np.median(times))
    steps = n * cfg.eval.max_steps
    rows.append({"episodes": n, "max_steps": cfg.eval.max_steps, "compile_s": compile_s, "wall_s": wall,
                 "episodes_per_s": n / wall, "env_steps_per_s": steps / wall,
                 "compute_dtype": cfg.model.compute_dtype,
                 "nonfinite": int(np.sum(np.asarray(results["nonfinite"]) > 0))})
    print(f"{n} episodes x {cfg.eval.max_steps} steps: compile {compile_s:.1f} s, run {wall:.2f} s "
          f"({n / wall:.0f} episodes/s, {steps / wall / 1e6:.2f} M env steps/s)", flush=True)
  report.write_benchmark(args.out, rows, "benchmarks/eval_throughput.py", sys.argv[1:], commit=started)
  return 0


if __name__ == "__main__":
  sys.exit(main())
