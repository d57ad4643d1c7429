"""Does a ring pressed onto the peg off-centre blow up the Square physics? (issue 9)

Learned Square policies failed at the insertion, and 2 of 250 of their episodes ended in non-finite states
late in the episode (RESULTS.md). This drives the scripted expert with a wrong belief about the nut once it
carries it: the nut's observed position is shifted by d (|d| uniform in [D_MIN, D_MAX], random direction),
so the expert centres the ring d off the peg's axis and then pushes down onto the peg's edge for the rest
of the episode, as those failures did. Prints success, the phases reached and the non-finite episodes.

    python benchmarks/square_misaligned.py --episodes 250 --steps 400
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from envs.robomimic import experts, square


def make_run(env, num: int, steps: int, d_min: float, d_max: float):
  init_fn, act_fn = experts.make("square")

  def act(obs, es, d_2, key):
    carrying = jnp.where(es["phase"] >= experts.S_CARRY, 1.0, 0.0)
    return act_fn(dict(obs, object=obs["object"].at[:2].add(carrying * d_2)), es, key)

  def run(key):
    k_env, k_expert, k_mag, k_dir = jax.random.split(key, 4)
    state = jax.vmap(env.reset)(jax.random.split(k_env, num))
    es = jax.vmap(init_fn)(jax.random.split(k_expert, num))
    mag_N = jax.random.uniform(k_mag, (num,), minval=d_min, maxval=d_max)
    ang_N = jax.random.uniform(k_dir, (num,), minval=0.0, maxval=2 * jnp.pi)
    d_Nx2 = mag_N[:, None] * jnp.stack([jnp.cos(ang_N), jnp.sin(ang_N)], -1)

    def body(carry, t):
      state, es = carry
      keys = jax.random.split(jax.random.fold_in(key, t), num)
      action_Nx7, es = jax.vmap(act)(state.obs, es, d_Nx2, keys)
      state = jax.vmap(env.step)(state, action_Nx7)
      return (state, es), es["phase"]

    (state, _), phase_TxN = jax.lax.scan(body, (state, es), jnp.arange(steps))
    return state.metrics, phase_TxN.max(0), d_Nx2

  return jax.jit(run, compiler_options=env.compiler_options)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--episodes", type=int, default=250)
  p.add_argument("--steps", type=int, default=400)
  p.add_argument("--d-min", type=float, default=0.005, help="smallest offset of the ring off the peg (m)")
  p.add_argument("--d-max", type=float, default=0.02, help="largest offset (m)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--out", default=None, help="write the summary JSON here")
  args = p.parse_args(argv)
  env = square.Square(max_steps=args.steps)
  t0 = time.perf_counter()
  metrics, phase_N, d_Nx2 = jax.device_get(make_run(env, args.episodes, args.steps, args.d_min, args.d_max)(
      jax.random.key(args.seed)))
  nonfinite = np.flatnonzero(np.asarray(metrics["nonfinite"]) > 0)
  d_mm_N = np.linalg.norm(d_Nx2, axis=-1) * 1e3
  summary = {"episodes": args.episodes, "steps": args.steps, "d_m": [args.d_min, args.d_max],
             "success": float(np.mean(metrics["success"])),
             "reached_lower": int(np.sum(phase_N == experts.S_LOWER)),
             "nonfinite": [{"episode": int(i), "d_mm": float(d_mm_N[i])} for i in nonfinite],
             "seconds": time.perf_counter() - t0, "backend": jax.default_backend()}
  print(json.dumps(summary))
  if args.out:
    with open(args.out, "w") as f:
      json.dump(summary, f, indent=2)
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
