"""Closed-loop evaluation: N episodes in one compiled graph.

``vmap`` over episodes, ``lax.scan`` over re-planning rounds: each round the policy maps the To-step
observation history of every episode to an H-step chunk (one batched forward pass), the first Ta
actions (aligned as in Diffusion Policy) are executed with an inner scan of env steps, and the history
is updated after every step. Done episodes are frozen by the env. Per-episode outputs: max reward
(Diffusion Policy's score averages these), success (coverage ever > 0.95), final coverage, length,
non-finite failure.

    python -m ejax.evaluate --ckpt runs/pusht-default [--episodes 1000] [--max-steps 300] [--ckpt RUN2 ...]

Several checkpoints of one architecture, and several energy-noise scales (``--noise-scale 0.5 1``), are
evaluated in one graph: ``vmap`` over stacked (params, noise scale) variants. ``--samples 1 8`` draws K
chunks per re-plan and runs their medoid (``Policy.chunk``), ``--action-steps 4 8`` executes Ta actions
of each chunk before re-planning (Diffusion Policy: 8), and ``--replan-noise fresh held`` draws new head
noise at every re-plan (the default) or holds each episode's first draw for the whole episode (the same
noise, so a similar observation gets a similar chunk and the policy does not switch modes at every
re-plan); one graph per (K, Ta, noise). ``--diagnose DIR`` writes
where the first checkpoint fails (``ejax.diagnose``: a per-episode CSV, the starts coloured by score, videos
of the worst episodes), recorded in the same graph as its scores.

Episodes are split over every device (``ejax.sharding``: initial states on the ``data`` axis, params
replicated; counts padded to a multiple of the device count, the padding's results dropped).

The same call gives the same results bit for bit. Another episode count gives each episode the same start
and, with one chunk per re-plan, the same noise (``draw_noise``'s batch is its leading axis; the arm tasks'
CPU chunks of ``EPISODE_CHUNK_CPU`` episodes each draw from their own key), but not always the same
floating point: a batch's matrix products and contact solves can round differently, and contacts grow the
difference (``benchmarks/episode_layout.py``). To look at one episode of an evaluation, record it in that
evaluation (``--diagnose``) rather than re-running its seed alone.

Across processes on a GPU, XLA picks convolution and GEMM kernels by timing candidates as it compiles
(autotuning), so two processes can round differently: an image checkpoint scored 0.8730 and 0.8769 in two
fresh processes of one H100. ``--deterministic`` asks for XLA's deterministic kernels instead
(``--xla_gpu_deterministic_ops=true``): the same checkpoint then scored 0.8657201528549194 in both
(benchmarks/RESULTS.md). It is another set of kernels, so its score is not the default's.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ejax import config, report, sharding
from ejax import policy as policy_lib

# (params, obs_hist_NxTxO, key) -> (N, Ta, A) actions to execute, env units
ActFn = Callable[[object, jax.Array, jax.Array], jax.Array]


def policy_act_fn(pol: policy_lib.Policy) -> ActFn:
  def act(params, obs_hist_NxTxO, key):
    return pol.executed(pol.chunk(params, obs_hist_NxTxO, key))
  return act


def random_act_fn(low: float, high: float, n_action_steps: int, action_dim: int = 2) -> ActFn:
  """Uniformly random absolute targets: the floor any trained policy must beat."""
  def act(params, obs_hist_NxTxO, key):
    del params
    shape = (obs_hist_NxTxO.shape[0], n_action_steps, action_dim)
    return jax.random.uniform(key, shape, minval=low, maxval=high)
  return act


def recorded_state_fn(env) -> Callable:
  """What a trace keeps of an (unbatched) env state: the env's ``record_state``, else ``obs["state"]``."""
  return getattr(env, "record_state", None) or (lambda state: state.obs["state"])


REPLAN_NOISE = ("fresh", "held")


def make_rollout(env, act_fn: ActFn, obs_fn: Callable, obs_horizon: int, n_action_steps: int,
                 max_steps: int, record: int = 0, replan_noise: str = "fresh"):
  """Returns ``rollout(params, init_states_Nx5, key) -> (results, trace)``, pure and jittable.

  ``replan_noise``: "fresh" gives each re-planning round its own key (``fold_in(key, round)``), "held"
  gives every round ``key`` itself, so each episode's policy noise is drawn once and held (the act
  function's draws are a function of the key and the episode's place in the batch).

  ``obs_fn(env_obs_batched) -> (N, O)``, or a pytree of (N, ...) arrays (frames + low-dim); ``record``
  > 0 keeps every step's recorded state (the env's ``record_state(state)``, default ``obs["state"]``:
  what its ``render_state`` draws), action and reward of the first ``record`` episodes in ``trace``,
  and the recorded state after reset as ``initial_state`` (for videos and MCAP logs)."""
  if replan_noise not in REPLAN_NOISE:
    raise ValueError(f"replan_noise={replan_noise!r}; valid: {REPLAN_NOISE}")
  num_rounds = math.ceil(max_steps / n_action_steps)
  step_v = jax.vmap(env.step)
  record_v = jax.vmap(recorded_state_fn(env))

  def rollout(params, init_states_Nx5, key):
    state = jax.vmap(env.reset_to)(init_states_Nx5)
    initial = record_v(state)[:record] if record else None
    # DP pads the history with the first observation; a pytree for image policies (frames + low-dim)
    hist_NxTxO = jax.tree.map(lambda x: jnp.repeat(x[:, None], obs_horizon, axis=1), obs_fn(state.obs))

    def env_step(carry, act_Nx2):
      state, hist = carry
      state = step_v(state, act_Nx2)
      hist = jax.tree.map(lambda h, o: jnp.concatenate([h[:, 1:], o[:, None]], axis=1), hist,
                          obs_fn(state.obs))
      out = {}
      if record:
        out = {"state": record_v(state)[:record], "action": act_Nx2[:record],
               "reward": state.reward[:record], "done": state.done[:record]}
      return (state, hist), out

    def plan(carry, round_idx):
      state, hist = carry
      round_key = key if replan_noise == "held" else jax.random.fold_in(key, round_idx)
      act_NxTaxA = act_fn(params, hist, round_key)
      carry, out = jax.lax.scan(env_step, (state, hist), jnp.swapaxes(act_NxTaxA, 0, 1))
      return carry, out

    (state, _), trace = jax.lax.scan(plan, (state, hist_NxTxO), jnp.arange(num_rounds))
    trace = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:])[:max_steps], trace)
    results = env.episode_results(state)  # the env's own: PushT's coverage-based, a task's success
    if record:
      trace["initial_state"] = initial
    return results, trace

  return rollout


def in_chunks(rollout: Callable, chunk: int | None, record: int = 0) -> Callable:
  """``rollout`` (``make_rollout``'s, built with ``record``) over at most ``chunk`` episodes at a time,
  still one graph: ``lax.map`` over chunks of the episode axis (the count padded with copies of the last
  initial state, whose results are dropped), chunk c drawing from ``fold_in(key, c)``. The trace holds the
  first ``record`` episodes, as unchunked: the first chunk's, or every chunk's joined when ``record`` is
  more than a chunk (``--diagnose`` records them all). With no chunk, or no more episodes than one,
  ``rollout`` itself: the same draws as before.

  For envs that set ``episode_chunk`` (the arm tasks on CPU: ``envs/robomimic/task.py`` says why), with
  ``chunk`` from ``episodes_per_chunk`` when the rollout is ``vmap``ped over several models. Only for act
  functions that treat episodes alike: ``sweep.evaluate_groups`` lays its batch out chunk by chunk."""
  def chunked(params, init_states_NxD, key):
    n = init_states_NxD.shape[0]
    if not chunk or n <= chunk:
      return rollout(params, init_states_NxD, key)
    num = -(-n // chunk)
    pad = jnp.repeat(init_states_NxD[-1:], num * chunk - n, axis=0)
    init_CxMxD = jnp.concatenate([init_states_NxD, pad]).reshape(num, chunk, -1)

    def one(args):
      c, init_MxD = args
      return rollout(params, init_MxD, jax.random.fold_in(key, c))

    results, trace = jax.lax.map(one, (jnp.arange(num), init_CxMxD))
    results = jax.tree.map(lambda x: x.reshape((num * chunk,) + x.shape[2:])[:n], results)
    if record <= chunk:
      return results, jax.tree.map(lambda x: x[0], trace)

    def join(path, x):  # (chunks, [T,] chunk, ...) -> ([T,] record, ...): episodes on axis 0 of initial_state
      axis = 0 if path[0].key == "initial_state" else 1
      x = jnp.moveaxis(x, 0, axis)
      x = x.reshape(x.shape[:axis] + (num * chunk,) + x.shape[axis + 2:])
      return jax.lax.slice_in_dim(x, 0, min(record, n), axis=axis)

    return results, jax.tree_util.tree_map_with_path(join, trace)

  return chunked


def episodes_per_chunk(env, num_models: int = 1) -> int | None:
  """Episodes of each of ``num_models`` models that one ``in_chunks`` chunk may hold. The env's
  ``episode_chunk`` bounds the whole vmapped batch, models x episodes, because that product is what one
  physics step sees: four Lift models x 250 episodes hang XLA's CPU runtime as 1,000 episodes of one model
  do. At least 1 (more models than the bound: one episode each); None where the env sets no bound."""
  chunk = getattr(env, "episode_chunk", None)
  return max(1, chunk // num_models) if chunk else None


def confidence_interval(x: np.ndarray, z: float = 1.96) -> tuple[float, float]:
  """95% interval of the mean: Wilson's for 0/1 outcomes, the normal approximation otherwise, clipped to
  [0, 1] when every value lies there (a score or a coverage cannot average below 0)."""
  x = np.asarray(x, np.float64)
  n = len(x)
  m = float(x.mean())
  if np.isin(x, (0.0, 1.0)).all():
    centre = (m + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(m * (1 - m) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half
  half = z * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else float("nan")
  if x.min() >= 0.0 and x.max() <= 1.0:
    return max(m - half, 0.0), min(m + half, 1.0)
  return m - half, m + half


def summarize(results: dict) -> dict:
  out = {"episodes": int(len(results["max_reward"]))}
  for name in [n for n in ("max_reward", "success", "final_coverage") if n in results]:
    lo, hi = confidence_interval(results[name])
    out[name] = {"mean": float(np.mean(results[name])), "ci95": [lo, hi]}
  out["mean_length"] = float(np.mean(results["length"]))
  out["nonfinite"] = int(np.sum(results["nonfinite"] > 0))
  out["score"] = out["max_reward"]["mean"]  # Diffusion Policy's test/mean_score
  return out


def initial_states(num_episodes: int, seed_start: int = 100000, env=None) -> np.ndarray:
  """``env``'s evaluation episodes (its ``initial_states``); without an env, PushT's (Diffusion Policy's
  test seeds seed_start, seed_start + 1, ...)."""
  if env is None:
    from envs.pusht import env as pusht_env
    return pusht_env.PushT.initial_states(num_episodes, seed_start)
  return np.asarray(env.initial_states(num_episodes, seed_start), np.float32)


def make_env(cfg):
  from envs import registry
  return registry.make(cfg.eval.env, max_steps=cfg.eval.max_steps)


def variant_act_fn(pol: policy_lib.Policy) -> ActFn:
  """Like ``policy_act_fn`` for a variant ``{"params": ..., "noise_scale": scalar}``: the noise scale is
  an array, so a sweep over it is a ``vmap`` like a sweep over checkpoints."""
  def act(variant, obs_hist_NxTxO, key):
    scaled = dataclasses.replace(pol, noise_scale=variant["noise_scale"])
    return scaled.executed(scaled.chunk(variant["params"], obs_hist_NxTxO, key))
  return act


def evaluate_params(pol: policy_lib.Policy, env, params_stack, num_episodes: int, key: jax.Array,
                    max_steps: int, seed_start: int = 100000, record: int = 0, noise_scale_K=None,
                    mesh: jax.sharding.Mesh | None = None, replan_noise: str = "fresh"):
  """Evaluate K stacked parameter sets (leading axis K), each with its noise scale (default: the policy's,
  the config's ``model.noise_scale``), on the same episodes in one graph, the episodes split over ``mesh``
  (default: every device); ``replan_noise`` as ``make_rollout``'s.

  Returns (per-variant list of per-episode numpy results, trace of the first variant, timings)."""
  k = jax.tree.leaves(params_stack)[0].shape[0]
  noise_scale_K = jnp.asarray(jnp.full((k,), pol.noise_scale) if noise_scale_K is None else noise_scale_K,
                              jnp.float32)
  variants = {"params": params_stack, "noise_scale": noise_scale_K}
  rollout = make_rollout(env, variant_act_fn(pol), pol.obs_vector, pol.obs_horizon, pol.n_action_steps,
                         max_steps, record, replan_noise)
  rollout = in_chunks(rollout, episodes_per_chunk(env, k), record)  # vmapped over the K variants below
  mesh = mesh or sharding.make_mesh()
  sweep = jax.jit(jax.vmap(rollout, in_axes=(0, None, None)), out_shardings=sharding.replicated(mesh),
                  compiler_options=getattr(env, "compiler_options", None))
  init, variants = place(initial_states(num_episodes, seed_start, env), variants, mesh)
  key = sharding.put(key, sharding.replicated(mesh))
  t0 = time.perf_counter()
  compiled = sweep.lower(variants, init, key).compile()
  t1 = time.perf_counter()
  results, trace = jax.block_until_ready(compiled(variants, init, key))
  t2 = time.perf_counter()
  results = jax.device_get(results)
  per_variant = [{name: np.asarray(v[i, :num_episodes]) for name, v in results.items()} for i in range(k)]
  trace = jax.tree.map(lambda x: np.asarray(x[0]), jax.device_get(trace)) if record else {}
  return per_variant, trace, {"compile_s": t1 - t0, "run_s": t2 - t1}


def load_run(workdir, max_steps: int | None = None):
  """A run directory's latest checkpoint as (policy, params, checkpoint record, env), the env built for
  ``max_steps`` (default: the run's ``eval.max_steps``): what the analysis scripts in ``benchmarks/``
  evaluate."""
  import ml_collections
  pol, params, rec = policy_lib.load(workdir)
  cfg = ml_collections.ConfigDict(rec["config"])
  cfg.eval.max_steps = max_steps or cfg.eval.max_steps
  return pol, params, rec, make_env(cfg)


def traced_run(pol: policy_lib.Policy, params, env, num_episodes: int, max_steps: int,
               seed_start: int = 100000, noise_scale: float | None = None):
  """One parameter set (``load_run``'s) on ``num_episodes`` episodes, every one recorded, policy key 0: what
  the analysis scripts in ``benchmarks/`` look at. ``noise_scale`` default: the policy's.

  Returns (per-episode numpy results, trace, (N,) episode lengths, timings, the noise scale used)."""
  from ejax import record as record_lib
  noise = pol.noise_scale if noise_scale is None else noise_scale
  results, trace, timing = evaluate_params(pol, env, jax.tree.map(lambda x: x[None], params), num_episodes,
                                           jax.random.PRNGKey(0), max_steps, seed_start, record=num_episodes,
                                           noise_scale_K=[noise])
  return results[0], trace, record_lib.episode_lengths(trace["done"]), timing, noise


def add_traced_run_args(ap: argparse.ArgumentParser, max_steps: int) -> argparse.ArgumentParser:
  """``traced_run``'s flags on an analysis script's parser: --ckpt, --episodes, --max-steps, --noise-scale,
  --seed-start."""
  ap.add_argument("--ckpt", required=True)
  ap.add_argument("--episodes", type=int, default=100)
  ap.add_argument("--max-steps", type=int, default=max_steps)
  ap.add_argument("--noise-scale", type=float, default=None, help="default: the checkpoint's")
  ap.add_argument("--seed-start", type=int, default=100000)
  return ap


def place(init_Nx5: np.ndarray, params, mesh: jax.sharding.Mesh):
  """-> (initial states padded and split over ``data``, params on ``mesh``). Params already on the mesh
  (a training state's, replicated or FSDP-sharded) stay as they are; others are replicated."""
  padded_Nx5, _ = sharding.pad_to_multiple(np.asarray(init_Nx5, np.float32), mesh)
  init = sharding.put(padded_Nx5, sharding.batch_sharding(mesh))

  def on_mesh(x):
    if isinstance(x, jax.Array) and getattr(x.sharding, "mesh", None) == mesh:
      return x
    return sharding.put(x, sharding.replicated(mesh))

  return init, jax.tree.map(on_mesh, params)


DETERMINISTIC_FLAG = "--xla_gpu_deterministic_ops=true"


def use_deterministic_kernels() -> None:
  """Adds XLA's deterministic-kernels flag to ``XLA_FLAGS`` (fresh processes then repeat a GPU score to the
  bit). XLA reads its flags when JAX starts a backend, so this must run before any array is made."""
  from jax._src import xla_bridge
  if xla_bridge.backends_are_initialized():
    raise RuntimeError("use_deterministic_kernels() must run before JAX starts a backend (before any "
                       f"array is made), else XLA never reads {DETERMINISTIC_FLAG}")
  flags = os.environ.get("XLA_FLAGS", "")
  if DETERMINISTIC_FLAG not in flags.split():
    os.environ["XLA_FLAGS"] = f"{flags} {DETERMINISTIC_FLAG}".strip()


def stack(params_list):
  return jax.tree.map(lambda *xs: jnp.stack(xs), *params_list)


def parse_args(argv):
  p = argparse.ArgumentParser(prog="python -m ejax.evaluate", description=__doc__.splitlines()[0])
  p.add_argument("--ckpt", action="append", required=True, help="run directory (repeatable: a sweep)")
  p.add_argument("--step", type=int, default=None, help="checkpoint step (default: latest)")
  p.add_argument("--episodes", type=int, default=None, help="episodes (default: the config's eval.num_envs)")
  p.add_argument("--max-steps", type=int, default=None,
                 help="env steps per episode (default: the config's eval.max_steps)")
  p.add_argument("--seed-start", type=int, default=100000)
  p.add_argument("--seed", type=int, default=0, help="policy noise seed")
  p.add_argument("--noise-scale", type=float, nargs="+", default=None,
                 help="energy-head noise scales to sweep (each checkpoint x each scale, one graph; default: "
                      "the first checkpoint's model.noise_scale, 1 unless set)")
  p.add_argument("--samples", type=int, nargs="+", default=None,
                 help="chunks drawn per re-plan, their medoid run (each K its own graph; default: the "
                      "config's model.inference_samples)")
  p.add_argument("--action-steps", type=int, nargs="+", default=None,
                 help="actions executed per chunk before re-planning (each Ta its own graph; default: the "
                      "config's data.n_action_steps)")
  p.add_argument("--replan-noise", nargs="+", choices=REPLAN_NOISE, default=["fresh"],
                 help="head noise at each re-plan: fresh draws (default) or each episode's first draw held "
                      "(each its own graph)")
  p.add_argument("--out", default=None, help="write the summary JSON here")
  p.add_argument("--diagnose", default=None, metavar="DIR",
                 help="where the first checkpoint fails (ejax.diagnose): per-episode CSV, a map of the "
                      "starts coloured by score, videos of the worst episodes")
  p.add_argument("--videos", type=int, default=8, help="with --diagnose: the N worst episodes as MP4")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="compute the checkpoint's network another way, its parameters unchanged (repeatable; "
                      f"keys: {', '.join(policy_lib.COMPUTE_KEYS)}), e.g. model.image_conv_impl=gemm")
  p.add_argument("--deterministic", action="store_true",
                 help=f"XLA's deterministic GPU kernels ({DETERMINISTIC_FLAG}): fresh processes repeat the "
                      "score to the bit (autotuned kernels may not); a different score from the default's")
  args = p.parse_args(argv)
  if args.videos < 0:
    p.error(f"--videos takes a count >= 0, got {args.videos}")
  if args.max_steps is not None and args.max_steps < 1:
    p.error(f"--max-steps takes a positive count, got {args.max_steps}")
  if args.samples and min(args.samples) < 1:
    p.error(f"--samples takes positive counts, got {args.samples}")
  if args.action_steps and min(args.action_steps) < 1:
    p.error(f"--action-steps takes positive counts, got {args.action_steps}")
  return args


def write_diagnosis(args, env, results: dict, trace: dict, episodes: int, k: int, ta: int,
                    commit: str, replan_noise: str = "fresh") -> None:
  from ejax import diagnose
  seeds_N = np.arange(args.seed_start, args.seed_start + episodes)
  caption = (f"{args.ckpt[0]}, noise {args.noise_scale[0]} ({replan_noise}), K {k}, Ta {ta}, {episodes} "
             f"episodes from seed {args.seed_start}; {report.device_name()}, commit {commit}")
  summary = diagnose.write(args.diagnose, env, seeds_N, initial_states(episodes, args.seed_start, env),
                           results, trace, args.videos, caption)
  counts = ", ".join(f"{name} {n}" for name, n in summary["bands"].items())
  print(f"diagnosis of {args.ckpt[0]} (noise {args.noise_scale[0]}, K {k}, Ta {ta}) in {args.diagnose}: "
        f"{counts}; {len(summary['videos'])} videos of the worst")


def main(argv=None) -> int:
  started = report.git_commit()  # the code the evaluation starts from; the tree may move while it runs
  args = parse_args(argv)
  if args.deterministic:
    use_deterministic_kernels()
  loaded = []
  for ckpt in args.ckpt:
    try:
      loaded.append(policy_lib.load(ckpt, args.step, compute=tuple(args.set)))
    except (FileNotFoundError, config.ConfigError) as e:
      print(f"error: {e}", file=sys.stderr)
      return 2
  pol, _, record = loaded[0]
  args.noise_scale = args.noise_scale or [pol.noise_scale]
  import ml_collections
  cfg = ml_collections.ConfigDict(record["config"])
  shapes = jax.tree.map(jnp.shape, loaded[0][1])
  for ckpt, (_, params, _) in zip(args.ckpt, loaded):
    if jax.tree.map(jnp.shape, params) != shapes:
      print(f"error: {ckpt} has another architecture than {args.ckpt[0]}; sweep one architecture",
            file=sys.stderr)
      return 2
  longest = pol.horizon - (pol.obs_horizon - 1)  # the chunk's steps from the current one on
  if args.action_steps and max(args.action_steps) > longest:
    print(f"error: --action-steps {max(args.action_steps)}: a chunk of {pol.horizon} steps with "
          f"{pol.obs_horizon} observation steps holds at most {longest} actions from now on", file=sys.stderr)
    return 2
  if args.max_steps:
    cfg.eval.max_steps = args.max_steps
  env = make_env(cfg)
  episodes = args.episodes or cfg.eval.num_envs
  runs = [(ckpt, rec, scale, params) for ckpt, (_, params, rec) in zip(args.ckpt, loaded)
          for scale in args.noise_scale]
  params_stack, noise_scale_K = stack([r[3] for r in runs]), [r[2] for r in runs]
  rows, timings = [], []
  print(f"{'checkpoint':32s} {'step':>7s} {'noise':>5s} {'K':>3s} {'Ta':>3s} {'replan':>6s} {'score':>7s} "
        f"{'95% CI':>15s} {'success':>8s} {'95% CI':>15s}")
  graphs = [(k, ta, rn) for k in args.samples or [pol.inference_samples]
            for ta in args.action_steps or [pol.n_action_steps] for rn in args.replan_noise]
  for k, ta, rn in graphs:
    pol_k = dataclasses.replace(pol, inference_samples=k, n_action_steps=ta)
    diagnose_here = bool(args.diagnose) and not timings  # the first graph records every episode
    per_variant, trace, timing = evaluate_params(pol_k, env, params_stack, episodes,
                                                 jax.random.key(args.seed), cfg.eval.max_steps,
                                                 args.seed_start, noise_scale_K=noise_scale_K,
                                                 record=episodes if diagnose_here else 0, replan_noise=rn)
    timings.append(dict(timing, inference_samples=k, action_steps=ta, replan_noise=rn))
    if diagnose_here:
      write_diagnosis(args, env, per_variant[0], trace, episodes, k, ta, started, rn)
    for (ckpt, rec, scale, _), res in zip(runs, per_variant):
      s = summarize(res)
      rows.append({"ckpt": ckpt, "step": rec["step"], "noise_scale": scale, "inference_samples": k,
                   "action_steps": ta, "replan_noise": rn, "max_steps": cfg.eval.max_steps, **s})
      ms, ss = s["max_reward"], s["success"]
      print(f"{ckpt:32s} {rec['step']:7d} {scale:5.2f} {k:3d} {ta:3d} {rn:>6s} {ms['mean']:7.3f} "
            f"[{ms['ci95'][0]:.3f}, {ms['ci95'][1]:.3f}] {ss['mean']:8.3f} "
            f"[{ss['ci95'][0]:.3f}, {ss['ci95'][1]:.3f}]")
    print(f"{len(runs)} variant(s) x {episodes} episodes in one graph (K = {k}, Ta = {ta}, {rn} noise): "
          f"compile {timing['compile_s']:.1f} s, run {timing['run_s']:.2f} s")
  if args.out:
    report.write_benchmark(args.out, rows, "-m ejax.evaluate", sys.argv[1:] if argv is None else argv,
                           commit=started, timing=timings[0], timings=timings)
  return 0


if __name__ == "__main__":
  sys.exit(main())
