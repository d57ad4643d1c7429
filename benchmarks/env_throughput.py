"""MJX PushT throughput: env steps/s of jit(vmap(step)) in one lax.scan, and compile time, per batch size.

    python benchmarks/env_throughput.py --num-envs 4096 16384 65536 --steps 300 [--out results.json]

Each batch: reset N envs (DP reset distribution), then one jitted scan of `--steps` env steps (10 physics
substeps each) with random absolute targets drawn inside the graph; the state is donated. Timed: compile
(lower + compile of the rollout), then `--repeats` executions after a warm-up run; steps/s counts env steps
(N * steps / seconds; x10 for physics substeps). Prints one JSON line per batch size and writes them all to
--out (default benchmarks/results/env_throughput.json).
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax import report
from envs.pusht import env as pusht_env


def make_rollout(env: pusht_env.PushT, n_steps: int, contact_bias: float):
  """One compiled graph: n_steps of vmap(env.step). Targets: uniform over the workspace, or (with probability
  `contact_bias` per env) near the block so pushes happen."""

  def rollout(state, key):
    def body(state, t):
      k_uniform, k_near, k_pick = jax.random.split(jax.random.fold_in(key, t), 3)
      n = state.done.shape[0]
      uniform_Nx2 = jax.random.uniform(k_uniform, (n, 2), minval=20.0, maxval=490.0)
      near_Nx2 = state.obs["state"][:, 2:4] + 40.0 * jax.random.normal(k_near, (n, 2))
      use_near_N = jax.random.uniform(k_pick, (n,)) < contact_bias
      act_Nx2 = jnp.where(use_near_N[:, None], near_Nx2, uniform_Nx2)
      return jax.vmap(env.step)(state, act_Nx2), None

    state, _ = jax.lax.scan(body, state, jnp.arange(n_steps))
    return state

  return jax.jit(rollout, donate_argnums=0, compiler_options=env.compiler_options)


def bench_one(env: pusht_env.PushT, num_envs: int, n_steps: int, repeats: int, contact_bias: float) -> dict:
  key_reset, key_act = jax.random.split(jax.random.key(0))
  reset = jax.jit(jax.vmap(env.reset))
  t0 = time.perf_counter()
  state = jax.block_until_ready(reset(jax.random.split(key_reset, num_envs)))
  reset_s = time.perf_counter() - t0

  rollout = make_rollout(env, n_steps, contact_bias)
  t0 = time.perf_counter()
  compiled = rollout.lower(state, key_act).compile()
  compile_s = time.perf_counter() - t0

  fresh = lambda: jax.block_until_ready(reset(jax.random.split(key_reset, num_envs)))
  final = jax.block_until_ready(compiled(fresh(), key_act))  # warm-up (allocations, autotuning)
  run_s = []
  for i in range(repeats):
    state = fresh()
    t0 = time.perf_counter()
    final = jax.block_until_ready(compiled(state, jax.random.fold_in(key_act, i + 1)))
    run_s.append(time.perf_counter() - t0)
  best = min(run_s)
  return {
    "num_envs": num_envs,
    "steps": n_steps,
    "substeps_per_step": env.n_substeps,
    "compile_s": round(compile_s, 3),
    "reset_compile_and_run_s": round(reset_s, 3),
    "run_s": [round(s, 4) for s in run_s],
    "steps_per_s": num_envs * n_steps / best,
    "physics_substeps_per_s": num_envs * n_steps * env.n_substeps / best,
    "nonfinite_envs": int(np.asarray(final.metrics["nonfinite"]).sum()),
    "mean_max_coverage": float(np.asarray(final.metrics["max_coverage"]).mean()),
  }


def parse_args(argv=None) -> argparse.Namespace:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--num-envs", type=int, nargs="+", default=[4096, 16384, 65536])
  parser.add_argument("--steps", type=int, default=300)
  parser.add_argument("--repeats", type=int, default=2)
  parser.add_argument("--contact-bias", type=float, default=0.5, help="fraction of targets near the block")
  parser.add_argument("--solver-iterations", type=int, default=None)
  parser.add_argument("--ls-iterations", type=int, default=None)
  parser.add_argument("--out", default="benchmarks/results/env_throughput.json")
  return parser.parse_args(argv)


def main(argv=None) -> list[dict]:
  args = parse_args(argv)

  env_kwargs = {"max_steps": args.steps}
  if args.solver_iterations is not None:
    env_kwargs["solver_iterations"] = args.solver_iterations
  if args.ls_iterations is not None:
    env_kwargs["ls_iterations"] = args.ls_iterations
  env = pusht_env.PushT(**env_kwargs)
  header = {
    "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    "commit": report.git_commit(),  # EJAX_COMMIT where the tree travels without .git
    "device": str(jax.devices()[0].device_kind),
    "backend": jax.default_backend(),
    "jax": jax.__version__,
    "python": platform.python_version(),
    "solver_iterations": env.mj_model.opt.iterations,
    "ls_iterations": env.mj_model.opt.ls_iterations,
    "contact_bias": args.contact_bias,
  }
  results = []
  for n in args.num_envs:
    row = {**header, **bench_one(env, n, args.steps, args.repeats, args.contact_bias)}
    print(json.dumps(row), flush=True)
    results.append(row)
  out = pathlib.Path(args.out)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(results, indent=1) + "\n")
  return results


if __name__ == "__main__":
  main()
