"""Scripted-expert demonstrations for the MJX robomimic tasks, written as Robomimic HDF5.

    python -m ejax.data.generate --task lift --num 200 --out lift_200.hdf5 [--attempts 1000]

Runs `attempts` expert episodes in one compiled graph (vmap over episodes, a while loop over steps that
stops once every episode is done), prints the expert's success rate over all of them (the measure of
envs/robomimic/README.md), keeps the first `num` successful episodes, each running POST_SUCCESS_STEPS (10)
steps past its first success, the expert going on (`--post-success-steps 0` cuts each at it, as robomimic's
demos are), and writes them with ejax.data.robomimic_hdf5.write: data/demo_i/{actions, rewards, dones,
states, obs/<key>}, mask/train and mask/valid (a seeded 90/10 split), env_args (with ``ejax_generate``:
the post-success steps; training on an older file without it, whose demos stop at the success, warns).
states[t] = [time, qpos, qvel] of the simulator before action t (robosuite's flattened state layout).
Each demo also holds actions_abs (T, 10): the goal pose each delta action set, as absolute actions
(ejax.data.abs_actions; what the `abs` experiment variants train on).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax.data import abs_actions, robomimic_hdf5
from ejax.data import episodes as episodes_lib

ROBOSUITE_NAMES = {"lift": "Lift", "can": "PickPlaceCan", "square": "NutAssemblySquare"}
# Steps each demo keeps past its expert's first success. Cut at it (0), Can's policies set the can down in its
# quadrant and left the gripper within the success test's release distance (the data show little of the
# retreat); on files with 10 more steps four H200 seeds per task pass: Lift 0.999, Can 0.983 (absolute
# actions), Square 0.973, and Lift and Square score as on the cut files (benchmarks/RESULTS.md, 2026-12-20).
POST_SUCCESS_STEPS = 10


def make_expert_rollout(env, init_fn, act_fn, max_steps: int, post_success: int = 0):
  """-> rollout(key, num, post_success=post_success) -> (trace dict of (T, N, ...) arrays, final env state,
  (N,) steps recorded after each episode's first success); pure and jittable. The steps recorded per
  episode are the final state's ``info["steps"]``. ``post_success`` > 0 keeps each episode running (and
  recorded) for that many steps after its first success instead of stopping it there, the expert going on
  with what it does (the arm tasks' experts: their retreat), up to ``max_steps``; the env's success metric
  stays its max. Passed to the rollout as an array it is traced: one compiled graph serves every count."""

  def rollout(key, num: int, post_success=post_success):
    key_env, key_expert, key_act = jax.random.split(key, 3)
    state = jax.vmap(env.reset)(jax.random.split(key_env, num))
    es = jax.vmap(init_fn)(jax.random.split(key_expert, num))

    def record(state, action_Nx7):
      d = state.data
      sim_state = jnp.concatenate([d.time[:, None], d.qpos, d.qvel], axis=1)
      return {"obs": state.obs, "actions": action_Nx7, "states": sim_state}

    example = jax.eval_shape(lambda s: record(s, jnp.zeros((num, env.action_size))), state)
    buf = jax.tree.map(lambda x: jnp.zeros((max_steps,) + x.shape, x.dtype), example)
    buf["rewards"] = jnp.zeros((max_steps, num), jnp.float32)

    def finished(state, extra_N):
      # the env's own done (success, time limit, non-finite), except that a success runs on for
      # post_success more steps
      succeeded = state.metrics["max_reward"] > 0
      stopped = (state.metrics["nonfinite"] > 0) | (state.info["steps"] >= max_steps)
      return stopped | jnp.where(succeeded, extra_N >= post_success, state.done)

    def cond(carry):
      t, state, _, _, extra_N = carry
      return (t < max_steps) & ~jnp.all(finished(state, extra_N))

    def body(carry):
      t, state, es, buf, extra_N = carry
      keys = jax.random.split(jax.random.fold_in(key_act, t), num)
      action_Nx7, es = jax.vmap(act_fn)(state.obs, es, keys)
      rec = record(state, action_Nx7)
      stop_N = finished(state, extra_N)
      after_N = (state.metrics["max_reward"] > 0) & ~stop_N  # past its success, still running
      state = jax.vmap(env.step)(state.replace(done=stop_N), action_Nx7)
      rec["rewards"] = state.reward
      buf = jax.tree.map(lambda b, r: b.at[t].set(r), buf, rec)
      return t + 1, state, es, buf, extra_N + after_N.astype(jnp.int32)

    zeros_N = jnp.zeros((num,), jnp.int32)
    _, state, _, buf, extra_N = jax.lax.while_loop(cond, body,
                                                   (jnp.zeros((), jnp.int32), state, es, buf, zeros_N))
    return buf, state, extra_N

  return rollout


def successful_episodes(trace: dict, success_N: np.ndarray, length_N: np.ndarray, num: int):
  """The first `num` successful episodes, each cut at its success step -> (Dataset, kept indices)."""
  kept = np.flatnonzero(success_N > 0)[:num]
  eps = []
  for i in kept:
    n = int(length_N[i])
    ep = {"actions": trace["actions"][:n, i].astype(np.float64), "states": trace["states"][:n, i],
          "rewards": trace["rewards"][:n, i].astype(np.float64),
          "dones": (np.arange(n) == n - 1).astype(np.int64)}
    for k, v in trace["obs"].items():
      ep[f"obs/{k}"] = v[:n, i]
    eps.append(ep)
  poses = [[ep[f"obs/{k}"] for k in abs_actions.POSE_KEYS] + [ep["actions"]] for ep in eps]
  for ep, act_abs in zip(eps, abs_actions.delta_to_abs_episodes(poses), strict=True):
    ep[abs_actions.ABS_KEY] = act_abs
  return episodes_lib.from_episodes(eps, "generated"), kept


def env_args(task: str, env, post_success: int = POST_SUCCESS_STEPS) -> dict:
  """robomimic's env_args for a generated file, and ``ejax_generate``: how the demos were cut (robomimic
  reads env_name, type and env_kwargs only)."""
  return {
    "env_name": ROBOSUITE_NAMES.get(task, task), "type": 1,
    "ejax_generate": {"post_success_steps": int(post_success)},
    "env_kwargs": {
      "ejax_env": task, "robots": ["Panda"], "control_freq": 20, "horizon": env.max_steps,
      "controller_configs": {"type": "OSC_POSE", "kp": 150, "damping_ratio": 1, "input_max": 1,
                             "input_min": -1, "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5],
                             "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
                             "uncouple_pos_ori": True, "control_delta": True},
      "reward_shaping": False, "n_substeps": env.n_substeps,
    },
  }


def batch_size(attempts: int, cap: int | None) -> int:
  """Episodes per batch: all at once when they fit ``cap`` (None: no cap), else the fewest equal batches
  that do (258 under 250: two of 129; the last batch's extra episodes are dropped)."""
  if not cap or attempts <= cap:
    return attempts
  batches = math.ceil(attempts / cap)
  return math.ceil(attempts / batches)


@functools.lru_cache(maxsize=4)
def _jitted_rollout(task: str, max_steps: int):
  """(env, jitted expert rollout) per task and episode length, kept: a second generate() of the same task
  (another post-success count or seed: both traced) reuses the compiled graph (~45 s for Lift on a CPU)."""
  from envs import registry
  from envs.robomimic import experts
  init_fn, act_fn = experts.make(task)
  env = registry.make(task, max_steps=max_steps)
  return env, jax.jit(make_expert_rollout(env, init_fn, act_fn, max_steps), static_argnums=1,
                      compiler_options=getattr(env, "compiler_options", None))


def generate(task: str, num: int, attempts: int, seed: int = 0, max_steps: int = 400, chunk: int = 0,
             progress: bool = False, post_success: int = POST_SUCCESS_STEPS):
  """-> (Dataset of the first `num` successful demos, None if none succeeded; env; summary dict).

  post_success keeps that many steps past each demo's first success (make_expert_rollout; 0 cuts each at
  it); the summary's mean_success_length is still the steps to the first success.

  chunk > 0 runs the attempts as batches of `chunk` episodes through one compiled graph (batch c draws
  from fold_in(key(seed), c)): the same work in less memory, with progress between batches. chunk = 0
  runs them all at once, unless that is more than the env's `episode_chunk` (the arm tasks on CPU, where
  XLA never finishes a vmap over 750 or more of their episodes): then as few equal batches as fit it."""
  env, rollout = _jitted_rollout(task, max_steps)
  chunk = chunk or batch_size(attempts, getattr(env, "episode_chunk", None))
  t0 = time.perf_counter()
  parts = []
  for c in range(-(-attempts // chunk)):
    key = jax.random.key(seed) if chunk == attempts else jax.random.fold_in(jax.random.key(seed), c)
    trace, state, extra = jax.device_get(jax.block_until_ready(rollout(key, chunk, jnp.int32(post_success))))
    parts.append((trace, state.metrics["max_reward"], state.info["steps"], state.metrics["nonfinite"], extra))
    if progress:
      done = sum(len(p[1]) for p in parts)
      ok = sum(float(np.sum(p[1])) for p in parts)
      print(f"  {done} episodes, {ok:.0f} successes, {time.perf_counter() - t0:.0f} s", file=sys.stderr,
            flush=True)
  wall = time.perf_counter() - t0
  # steps axis first in the trace: concatenate batches along the episode axis (1), pad steps to max_steps
  trace = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1)[:, :attempts], *[p[0] for p in parts])
  success_N = np.concatenate([p[1] for p in parts])[:attempts]
  length_N = np.concatenate([p[2] for p in parts])[:attempts]
  nonfinite_N = np.concatenate([p[3] for p in parts])[:attempts]
  first_success_N = length_N - np.concatenate([p[4] for p in parts])[:attempts]  # steps to the first success
  ds = successful_episodes(trace, success_N, length_N, num)[0] if success_N.any() else None
  from ejax import evaluate
  lo, hi = evaluate.confidence_interval(success_N)
  summary = {"task": task, "attempts": attempts, "success_rate": float(success_N.mean()),
             "success_ci95": [lo, hi], "successes": int(success_N.sum()),
             "mean_success_length": float(first_success_N[success_N > 0].mean()) if success_N.any() else None,
             "post_success_steps": post_success, "nonfinite": int(np.sum(nonfinite_N > 0)), "chunk": chunk,
             "max_steps": max_steps, "seed": seed, "wall_s_with_compile": wall,
             "device": str(jax.devices()[0].device_kind)}
  return ds, env, summary


def split_masks(num: int, seed: int, valid_ratio: float = 0.1) -> dict[str, list[str]]:
  names = [f"demo_{i}" for i in range(num)]
  order = np.random.default_rng(seed).permutation(num)
  n_valid = max(1, int(round(num * valid_ratio))) if num > 1 else 0
  valid = sorted((names[i] for i in order[:n_valid]), key=robomimic_hdf5.demo_sort_key)
  train = sorted((names[i] for i in order[n_valid:]), key=robomimic_hdf5.demo_sort_key)
  return {"train": train, "valid": valid}


def parse_args(argv):
  p = argparse.ArgumentParser(prog="python -m ejax.data.generate", description=__doc__.splitlines()[0])
  p.add_argument("--task", required=True, help="lift, can or square")
  p.add_argument("--num", type=int, required=True, help="successful demonstrations to write")
  p.add_argument("--out", required=True, help="HDF5 file to write")
  p.add_argument("--attempts", type=int, default=0, help="expert episodes run (default: 1.25 num + 8)")
  p.add_argument("--max-steps", type=int, default=400)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--chunk", type=int, default=0,
                 help="episodes per compiled batch (default: all at once; on CPU, batches of at most the "
                      "env's episode_chunk)")
  p.add_argument("--post-success-steps", type=int, default=POST_SUCCESS_STEPS,
                 help=f"keep this many steps past each demo's first success, the expert going on (default "
                      f"{POST_SUCCESS_STEPS}; 0 cuts each at it, as robomimic's demos are)")
  p.add_argument("--summary", default=None, help="also write the summary JSON here")
  return p.parse_args(argv)


def main(argv=None) -> int:
  args = parse_args(argv)
  from envs.robomimic import experts
  if args.task not in experts.EXPERTS:
    print(f"error: no scripted expert for task {args.task!r}; known: {sorted(experts.EXPERTS)}",
          file=sys.stderr)
    return 2
  attempts = args.attempts or int(np.ceil(1.25 * args.num)) + 8
  if args.post_success_steps < 0:
    print(f"error: --post-success-steps must be >= 0, got {args.post_success_steps}", file=sys.stderr)
    return 2
  ds, env, summary = generate(args.task, args.num, attempts, args.seed, args.max_steps, args.chunk,
                              progress=True, post_success=args.post_success_steps)
  print(json.dumps(summary, indent=2))
  got = ds.num_episodes if ds is not None else 0
  if got < args.num:
    print(f"error: only {got} of {attempts} episodes succeeded, {args.num} asked for; "
          f"raise --attempts", file=sys.stderr)
    return 1
  masks = split_masks(args.num, args.seed)
  robomimic_hdf5.write(args.out, ds, env_args=env_args(args.task, env, args.post_success_steps), masks=masks)
  print(f"wrote {ds.num_episodes} demos ({ds.num_steps} steps) to {args.out}")
  if args.summary:
    with open(args.summary, "w") as f:
      json.dump(summary, f, indent=2)
  return 0


if __name__ == "__main__":
  sys.exit(main())
