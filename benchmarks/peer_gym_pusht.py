"""The peer: reference gym-pusht (pymunk, CPU) as a Gymnasium vector env, one worker process per CPU core,
driven by the same policy on the accelerator; then ejax's evaluator on the same episodes, same machine.

    python benchmarks/peer_gym_pusht.py [--ckpt RUN_DIR] [--episodes 1000] [--workers N] [--out FILE]
                                        [--per-episode FILE] [--paired-noise]

Protocol of Diffusion Policy's PushT runner: DP's test seeds (100000, ...), ``--max-steps`` steps per
episode, the policy re-planning every Ta = 8 steps from the last To = 2 observations. The peer runs the
episodes in waves of ``--workers`` envs (one per worker, as DP's AsyncVectorEnv); each step of a wave
is one vector-env step, each re-plan one batched policy call on the accelerator. gym-pusht observes
``state`` (agent xy, block xy, angle); DP's 9 keypoints are computed from it on the accelerator
(``envs.pusht.geometry.keypoints``, a few FLOPs), so both sides feed the policy identical features.
Without ``--ckpt`` the policy has random weights (the cost does not depend on them).

Timed (after a warm-up wave that also compiles the policy call): wall seconds for all episodes, and
for ejax the rollout after compile. Reports episodes/s of each and their ratio. gym-pusht is a
test-only dependency (``scripts/setup.sh`` installs it), never imported by the library.

The simulator gap: ``--per-episode FILE`` writes both simulators' per-episode max reward and success (JSON)
and the paired comparison (ejax - peer, episode by episode: mean difference with the 95% normal interval
of the paired difference, the correlation of the scores); the summary also goes into the row.
``--paired-noise`` gives every episode its own policy noise, ``fold_in(fold_in(key, round), seed)``, on
both sides, so an episode sees the same noise whichever batch it runs in and the two simulators differ in
the physics alone (ejax's side then runs one jitted rollout on the default device instead of
``evaluate_params``). Without it each side draws its noise per batch, as before: the same seeds, other noise.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax import config, evaluate, policy, report


def make_vector_env(workers: int):
  import gymnasium

  def make():  # runs in the worker process
    import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)

    from envs.pusht import seeds  # NumPy only

    class DPSeeds(gymnasium.Wrapper):
      """reset(seed=s) starts from Diffusion Policy's RandomState(s) state, as ejax's evaluator does
      (gym-pusht itself draws from gymnasium's PCG64)."""
      def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options={"reset_to_state": seeds.initial_states([seed])[0]})

    return DPSeeds(gymnasium.make("gym_pusht/PushT-v0", obs_type="state", max_episode_steps=1 << 30))
  # spawn, not fork: a forked JAX process can deadlock
  return gymnasium.vector.AsyncVectorEnv([make] * workers, context="spawn",
                                         autoreset_mode=gymnasium.vector.AutoresetMode.DISABLED)


def per_episode_noise(act_fn):
  """``act(params, hist_NxTxO, key)`` -> ``act(params, hist_NxTxO, key, seeds_N)`` where episode i draws
  its noise from ``fold_in(key, seeds_N[i])`` alone: the same whichever batch it runs in."""
  def act(params, hist_NxTxO, key, seeds_N):
    def one(hist_TxO, seed):
      return act_fn(params, hist_TxO[None], jax.random.fold_in(key, seed))[0]
    return jax.vmap(one)(hist_NxTxO, seeds_N)
  return act


def peer_act_fn(pol: policy.Policy, paired_noise: bool = False):
  """jit((params, state_hist NxTx5, key, seeds_N) -> (N, Ta, 2)): gym-pusht states -> the policy's
  features; the seeds pick each episode's noise under ``paired_noise`` (else unused)."""
  from envs.pusht import geometry

  def features(state_Nx5):
    kp_Nx9x2 = jax.vmap(geometry.keypoints)(state_Nx5[:, 2:5])
    return pol.obs_vector({"state": state_Nx5, "agent_pos": state_Nx5[:, :2], "keypoint": kp_Nx9x2})

  policy_act = evaluate.policy_act_fn(pol)
  paired_act = per_episode_noise(policy_act)

  def act(params, state_hist_NxTx5, key, seeds_N):
    n, t = state_hist_NxTx5.shape[:2]
    obs = features(state_hist_NxTx5.reshape(n * t, 5))
    hist = obs.reshape((n, t) + obs.shape[1:])
    return paired_act(params, hist, key, seeds_N) if paired_noise else policy_act(params, hist, key)
  return jax.jit(act)


def run_peer(venv, act, params, seeds: list[int], max_steps: int, obs_horizon: int, n_action_steps: int,
             key: jax.Array, paired_noise: bool = False) -> dict:
  """One wave: ``len(seeds)`` episodes in the vector env. -> per-episode max reward and success.
  Re-plan keys: ``fold_in(key, step)``, or under ``paired_noise`` ``fold_in(key, round)`` as ejax's
  rollout folds them (the act then folds in each episode's seed)."""
  seeds_N = jnp.asarray(seeds, jnp.uint32)
  state_Nx5, _ = venv.reset(seed=seeds)
  hist = np.repeat(state_Nx5[:, None], obs_horizon, axis=1)
  max_reward = np.zeros(len(seeds))
  done = np.zeros(len(seeds), bool)
  success = np.zeros(len(seeds), bool)
  for t in range(0, max_steps, n_action_steps):
    plan_key = jax.random.fold_in(key, t // n_action_steps if paired_noise else t)
    act_NxTaxA = np.asarray(act(params, jnp.asarray(hist, jnp.float32), plan_key, seeds_N))
    for k in range(min(n_action_steps, max_steps - t)):
      state_Nx5, reward, terminated, _, info = venv.step(act_NxTaxA[:, k])
      max_reward = np.where(done, max_reward, np.maximum(max_reward, reward))
      success |= ~done & np.asarray(info.get("is_success", terminated), bool)
      done |= terminated
      hist = np.concatenate([hist[:, 1:], state_Nx5[:, None]], axis=1)
    if done.all():  # DP's runner stops a wave once every env is done
      break
  return {"max_reward": max_reward, "success": success.astype(np.float32)}


def run_ejax_paired(pol: policy.Policy, env, params, seeds: list[int], key: jax.Array, max_steps: int):
  """ejax's rollout (``evaluate.make_rollout``) on ``seeds`` with per-episode noise, as the peer's under
  ``--paired-noise``. -> (per-episode results, timings)."""
  act = per_episode_noise(evaluate.policy_act_fn(pol))
  rollout = evaluate.make_rollout(env, lambda v, hist, k: act(v["params"], hist, k, v["seeds"]),
                                  pol.obs_vector, pol.obs_horizon, pol.n_action_steps, max_steps)
  fn = jax.jit(lambda v, init, k: rollout(v, init, k)[0],
               compiler_options=getattr(env, "compiler_options", None))
  variant = {"params": params, "seeds": jnp.asarray(seeds, jnp.uint32)}
  init = jnp.asarray(evaluate.initial_states(len(seeds), seeds[0], env))
  t0 = time.perf_counter()
  compiled = fn.lower(variant, init, key).compile()
  t1 = time.perf_counter()
  results = jax.device_get(jax.block_until_ready(compiled(variant, init, key)))
  t2 = time.perf_counter()
  return {k: np.asarray(v) for k, v in results.items()}, {"compile_s": t1 - t0, "run_s": t2 - t1}


def paired_summary(ejax: dict, peer: dict, z: float = 1.96) -> dict:
  """ejax - peer, episode by episode: for max reward (the score) and success, each side's mean and the
  mean paired difference with its 95% normal interval; the correlation of the per-episode scores; the
  success agreement table."""
  n = len(peer["max_reward"])
  out = {"episodes": n}
  for name in ("max_reward", "success"):
    a, b = (np.asarray(x[name], np.float64) for x in (ejax, peer))
    d = a - b
    half = z * float(d.std(ddof=1)) / np.sqrt(n) if n > 1 else float("nan")
    out[name] = {"ejax": float(a.mean()), "peer": float(b.mean()), "diff": float(d.mean()),
                 "diff_ci95": [float(d.mean()) - half, float(d.mean()) + half],
                 "ejax_ci95": list(evaluate.confidence_interval(a)),
                 "peer_ci95": list(evaluate.confidence_interval(b))}
  a, b = (np.asarray(x["max_reward"], np.float64) for x in (ejax, peer))
  defined = n > 1 and a.std() > 0 and b.std() > 0
  out["score_corr"] = float(np.corrcoef(a, b)[0, 1]) if defined else float("nan")
  sa, sb = (np.asarray(x["success"]) > 0.5 for x in (ejax, peer))
  out["success_both"], out["success_ejax_only"] = int((sa & sb).sum()), int((sa & ~sb).sum())
  out["success_peer_only"], out["success_neither"] = int((~sa & sb).sum()), int((~sa & ~sb).sum())
  return out


def parse_args(argv=None) -> argparse.Namespace:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--exp", default="pusht")
  p.add_argument("--set", dest="overrides", action="append", default=[])
  p.add_argument("--ckpt", default=None, help="a run directory; default: random weights")
  p.add_argument("--episodes", type=int, default=1000)
  p.add_argument("--workers", type=int, default=os.cpu_count())
  p.add_argument("--max-steps", type=int, default=300)
  p.add_argument("--out", default="benchmarks/results/peer_gym_pusht.json")
  p.add_argument("--per-episode", default=None, help="JSON of both sides' per-episode results and the "
                 "paired comparison")
  p.add_argument("--paired-noise", action="store_true", help="each episode's policy noise from its seed, "
                 "the same on both sides")
  return p.parse_args(argv)


def main(argv=None) -> int:
  started = report.git_commit()  # the commit this run started from
  args = parse_args(argv)
  cfg = config.apply_overrides(config.load(args.exp), args.overrides + [f"eval.max_steps={args.max_steps}"])
  env = evaluate.make_env(cfg)
  if args.ckpt:
    pol, params, _ = policy.load(args.ckpt)
  else:
    pol, params = policy.untrained(cfg, env, jax.random.key(0))
  seeds = list(range(cfg.eval.seed_start, cfg.eval.seed_start + args.episodes))
  workers = min(args.workers, args.episodes)
  waves = [seeds[i:i + workers] for i in range(0, len(seeds), workers)]
  if len(waves[-1]) < workers:  # a vector env has a fixed size: pad the last wave with further seeds
    waves[-1] = waves[-1] + list(range(seeds[-1] + 1, seeds[-1] + 1 + workers - len(waves[-1])))

  act = peer_act_fn(pol, args.paired_noise)
  venv = make_vector_env(workers)
  key = jax.random.key(cfg.eval.seed)
  try:
    run_peer(venv, act, params, waves[0], min(args.max_steps, 2 * pol.n_action_steps), pol.obs_horizon,
             pol.n_action_steps, key, args.paired_noise)  # warm-up: worker start-up, policy compile
    t0 = time.perf_counter()
    peer = [run_peer(venv, act, params, w, args.max_steps, pol.obs_horizon, pol.n_action_steps, key,
                     args.paired_noise) for w in waves]
    peer_s = time.perf_counter() - t0
  finally:
    venv.close()
  peer_results = {k: np.concatenate([r[k] for r in peer])[:args.episodes] for k in peer[0]}

  if args.paired_noise:
    ejax_results, timing = run_ejax_paired(pol, env, params, seeds, key, args.max_steps)
  else:
    params_1 = jax.tree.map(lambda x: x[None], params)
    per_variant, _, timing = evaluate.evaluate_params(pol, env, params_1, args.episodes, key,
                                                      args.max_steps, cfg.eval.seed_start)
    ejax_results = per_variant[0]
  ejax_s = timing["run_s"]
  ours = evaluate.summarize(ejax_results)
  row = {"episodes": args.episodes, "max_steps": args.max_steps, "workers": workers,
         "peer_wall_s": peer_s, "peer_episodes_per_s": args.episodes / peer_s,
         "peer_score": float(peer_results["max_reward"].mean()),
         "peer_success": float(peer_results["success"].mean()),
         "ejax_wall_s": ejax_s, "ejax_compile_s": timing["compile_s"],
         "ejax_episodes_per_s": args.episodes / ejax_s, "ejax_score": ours["score"],
         "ejax_success": ours["success"]["mean"], "speedup": peer_s / ejax_s,
         "policy": args.ckpt or "random weights", "compute_dtype": cfg.model.compute_dtype,
         "noise": "per-episode" if args.paired_noise else "per-batch"}
  if args.per_episode:
    paired = paired_summary(ejax_results, peer_results)
    row["paired"] = paired
    per_ep = {"seeds": seeds, "paired": paired, "row": row,
              "ejax": {k: np.asarray(v).tolist() for k, v in ejax_results.items()},
              "peer": {k: np.asarray(v).tolist() for k, v in peer_results.items()}}
    pathlib.Path(args.per_episode).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(args.per_episode).write_text(json.dumps(per_ep))
  print(f"{args.episodes} episodes x {args.max_steps} steps: gym-pusht x {workers} workers {peer_s:.1f} s "
        f"({row['peer_episodes_per_s']:.1f} episodes/s), ejax {ejax_s:.2f} s after a "
        f"{timing['compile_s']:.1f} s compile ({row['ejax_episodes_per_s']:.0f} episodes/s): "
        f"{row['speedup']:.1f}x", flush=True)
  if args.per_episode:
    s, c = paired["max_reward"], paired["success"]
    print(f"paired (ejax - gym-pusht) over {args.episodes} episodes: score {s['ejax']:.3f} - {s['peer']:.3f} "
          f"= {s['diff']:+.3f} (95% CI {s['diff_ci95'][0]:+.3f} to {s['diff_ci95'][1]:+.3f}); success "
          f"{c['ejax']:.3f} - {c['peer']:.3f} = {c['diff']:+.3f} (95% CI {c['diff_ci95'][0]:+.3f} to "
          f"{c['diff_ci95'][1]:+.3f}); score correlation {paired['score_corr']:.3f}", flush=True)
  argv = sys.argv[1:] if argv is None else argv
  report.write_benchmark(args.out, [row], "benchmarks/peer_gym_pusht.py", argv, commit=started)
  return 0


if __name__ == "__main__":
  sys.exit(main())
