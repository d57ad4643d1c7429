"""Where gym-pusht and ejax's MJX PushT part on the episodes of a paired run (``peer_gym_pusht.py
--paired-noise --per-episode FILE``) whose scores differ most.

    python benchmarks/reports/sim_gap_cpu/divergence.py --ckpt RUN_DIR --per-episode FILE [--top 8]
        [--seeds S ...] [--out FILE]

For each chosen seed, with the run's per-episode noise (so the two sides see the same noise):
  1. closed loop in gym-pusht (in process, one env) and in ejax (one jitted rollout): the first step where
     the block poses differ by more than 1 px (or 0.02 rad), and what was happening then (contacts, the
     block's distance to a wall, the agent's depth inside the block, its speed);
  2. open loop: gym-pusht's actions of that episode replayed in MJX from the same start: the first step the
     block is off by more than 1 px (physics alone, no policy feedback);
  3. teacher forcing along gym-pusht's trajectory: for every step, MJX one step and stateless pymunk one step
     from the same state (agent position and velocity, block at rest at its pose): the model error on
     identical inputs, and stateless vs stateful pymunk (the block's pending velocity, cached impulses).
Also checks that the closed-loop reruns reproduce the paired run's per-episode scores.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ejax import evaluate, policy
from envs.pusht import env as pusht_env
from envs.pusht import geometry, physics, reference
from envs.pusht import seeds as seeds_lib

REPO = pathlib.Path(__file__).resolve().parents[3]


def peer_module():
  spec = importlib.util.spec_from_file_location("peer_gym_pusht", REPO / "benchmarks" / "peer_gym_pusht.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def corners_np(pose_3):
  """gym-pusht's 8 T corners in world pixels, float64 NumPy (geometry.corners' maths)."""
  c, s = np.cos(pose_3[2]), np.sin(pose_3[2])
  return geometry.T_RECTS_2x4x2.reshape(8, 2) @ np.array([[c, -s], [s, c]]).T + np.asarray(pose_3[:2])


def t_polygon(pose_3):
  from shapely.geometry import Polygon
  from shapely.ops import unary_union
  c = corners_np(pose_3)
  return unary_union([Polygon(c[:4]), Polygon(c[4:])])


def situation(pose_3, agent_2, agent_vel_2) -> dict:
  """Block's distance to the nearest wall face (7 / 504), the agent disc's depth into the T (> 0: overlap),
  its speed."""
  from shapely.geometry import Point
  c = corners_np(pose_3)
  wall = float(min((c - physics.WALL_LO).min(), (physics.WALL_HI - c).min()))
  poly, pt = t_polygon(pose_3), Point(*agent_2)
  d = poly.boundary.distance(pt)
  signed = -d if poly.contains(pt) else d
  return {"wall_dist_px": wall, "agent_depth_px": float(15.0 - signed),
          "agent_speed": float(np.hypot(*agent_vel_2))}


def pose_err(a_3, b_3):
  da = (a_3[2] - b_3[2] + np.pi) % (2 * np.pi) - np.pi
  return float(np.hypot(a_3[0] - b_3[0], a_3[1] - b_3[1])), float(abs(da))


def peer_episode(act, params, seed, key, max_steps, obs_horizon, n_action_steps):
  """gym-pusht closed loop, one env: per-step states (after the step), agent velocity, actions, rewards."""
  env = reference.make_env()
  state = reference.reset_to(env, seeds_lib.initial_states([seed])[0])
  hist = np.repeat(state[None, None], obs_horizon, axis=1)
  rec = {"state": [state], "agent_vel": [reference.agent_state(env)[1]], "action": [], "reward": [],
         "n_contacts": []}
  seeds_N = jnp.asarray([seed], jnp.uint32)
  for t in range(0, max_steps, n_action_steps):
    plan_key = jax.random.fold_in(key, t // n_action_steps)
    acts = np.asarray(act(params, jnp.asarray(hist, jnp.float32), plan_key, seeds_N))[0]
    for k in range(min(n_action_steps, max_steps - t)):
      state, reward, terminated, _, info = env.step(acts[k])
      rec["state"].append(np.asarray(state, np.float64))
      rec["agent_vel"].append(reference.agent_state(env)[1])
      rec["action"].append(acts[k])
      rec["reward"].append(reward)
      rec["n_contacts"].append(info["n_contacts"])
      hist = np.concatenate([hist[:, 1:], np.asarray(state)[None, None]], axis=1)
      if terminated:
        return {k: np.asarray(v) for k, v in rec.items()}, env
  return {k: np.asarray(v) for k, v in rec.items()}, env


def ejax_rollout(peer, pol, env, max_steps):
  """ejax closed loop, as the paired run's ``run_ejax_paired`` for one seed, recording the trajectory."""
  act = peer.per_episode_noise(evaluate.policy_act_fn(pol))
  rollout = evaluate.make_rollout(env, lambda v, hist, k: act(v["params"], hist, k, v["seeds"]),
                                  pol.obs_vector, pol.obs_horizon, pol.n_action_steps, max_steps, record=1)
  return jax.jit(rollout)


def ejax_episode(rollout, env, params, seed, key):
  variant = {"params": params, "seeds": jnp.asarray([seed], jnp.uint32)}
  init = jnp.asarray(evaluate.initial_states(1, seed, env))
  results, trace = rollout(variant, init, key)
  first = jax.vmap(env.reset_to)(init).obs["state"][0]
  n = int(results["length"][0])
  states = np.concatenate([np.asarray(first)[None], np.asarray(trace["state"][:n, 0])], 0)
  return {"state": states.astype(np.float64), "action": np.asarray(trace["action"][:n, 0]),
          "reward": np.asarray(trace["reward"][:n, 0]), "max_reward": float(results["max_reward"][0])}


def open_loop_fn(env):
  """MJX from the seed's start under the given actions (no freezing: physics only). -> (T+1, 5) states."""
  @jax.jit
  def run(init, acts):
    state = env.reset_to(init)

    def body(data, a):
      data = physics.step(env.mjx_model, data, a, env.n_substeps)
      return data, jnp.concatenate([physics.agent_pos(data), physics.block_pose(data)])
    _, out = jax.lax.scan(body, state.data, acts)
    return state.obs["state"], out

  def open_loop(init_5, actions_Tx2, max_steps):
    t = len(actions_Tx2)
    acts = np.concatenate([actions_Tx2, np.repeat(actions_Tx2[-1:], max_steps - t, 0)])  # one compile
    first, out = run(jnp.asarray(init_5, jnp.float32), jnp.asarray(acts, jnp.float32))
    return np.concatenate([np.asarray(first)[None], np.asarray(out)[:t]], 0).astype(np.float64)
  return open_loop


def teacher_forced_fn(env, max_steps):
  """For each step t of gym-pusht's trajectory: block pose after one step of MJX and of stateless pymunk,
  both from (agent pos, agent vel, block pose) at t with the block at rest."""
  @jax.jit
  @jax.vmap
  def mjx_step(agent_2, vel_2, block_3, a_2):
    data = physics.set_physics_state(env._data0, agent_2, vel_2, block_3)
    data = physics.step(env.mjx_model, data, a_2, env.n_substeps)
    return physics.block_pose(data)

  def teacher_forced(peer_rec):
    n = len(peer_rec["action"])
    st, vel, act = peer_rec["state"][:n], peer_rec["agent_vel"][:n], peer_rec["action"]
    def pad(x):  # to max_steps rows: one compile
      return jnp.asarray(np.concatenate([x, np.repeat(x[-1:], max_steps - n, 0)]), jnp.float32)
    mjx_out = np.asarray(mjx_step(pad(st[:, :2]), pad(vel), pad(st[:, 2:]), pad(act)), np.float64)[:n]
    return mjx_out, pymunk_stateless(st, vel, act)
  return teacher_forced


def pymunk_stateless(st, vel, act):
  n = len(act)
  ref_env = reference.make_env()
  pym_out = np.stack([reference.stateless_step(ref_env, st[i, :2], vel[i], st[i, 2:], act[i])[0]
                      for i in range(n)])
  return pym_out


def max_move(from_Tx2, to_Tx2) -> float:
  return float(np.hypot(*(np.asarray(to_Tx2) - np.asarray(from_Tx2)).T).max())


def first_over(err_px, err_rad, px=1.0, rad=0.02):
  idx = np.nonzero((np.asarray(err_px) > px) | (np.asarray(err_rad) > rad))[0]
  return int(idx[0]) if len(idx) else None


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--ckpt", required=True)
  p.add_argument("--per-episode", required=True)
  p.add_argument("--top", type=int, default=8)
  p.add_argument("--random", type=int, default=0, help="and this many other episodes drawn at random "
                 "(NumPy default_rng(0)), a sample of the whole run")
  p.add_argument("--seeds", type=int, nargs="*", default=None, help="these seeds instead of the top ones")
  p.add_argument("--out", default=None)
  args = p.parse_args(argv)
  run = json.loads(pathlib.Path(args.per_episode).read_text())
  max_steps = run["row"]["max_steps"]
  e_score, p_score = np.asarray(run["ejax"]["max_reward"]), np.asarray(run["peer"]["max_reward"])
  if args.seeds:
    chosen = [run["seeds"].index(s) for s in args.seeds]
  else:
    chosen = list(np.argsort(-np.abs(e_score - p_score))[:args.top])
    rest = np.setdiff1d(np.arange(len(e_score)), chosen)
    chosen += list(np.random.default_rng(0).choice(rest, args.random, replace=False)) if args.random else []
  peer = peer_module()
  pol, params, _ = policy.load(args.ckpt)
  env = pusht_env.PushT(max_steps=max_steps)
  key = jax.random.key(0)  # the benchmark's key: cfg.eval.seed, 0 by default
  act = peer.peer_act_fn(pol, paired_noise=True)
  rollout, open_loop = ejax_rollout(peer, pol, env, max_steps), open_loop_fn(env)
  teacher_forced = teacher_forced_fn(env, max_steps)
  rows = []
  for i in chosen:
    seed = run["seeds"][i]
    p_rec, _ = peer_episode(act, params, seed, key, max_steps, pol.obs_horizon, pol.n_action_steps)
    e_rec = ejax_episode(rollout, env, params, seed, key)
    n = min(len(p_rec["state"]), len(e_rec["state"]))
    cl = [pose_err(p_rec["state"][t, 2:], e_rec["state"][t, 2:]) for t in range(n)]
    t_cl = first_over(*zip(*cl))
    ol = open_loop(seeds_lib.initial_states([seed])[0], p_rec["action"], max_steps)
    ol_err = [pose_err(p_rec["state"][t, 2:], ol[t, 2:]) for t in range(len(ol))]
    t_ol = first_over(*zip(*ol_err))
    mjx_tf, pym_tf = teacher_forced(p_rec)
    nxt = p_rec["state"][1:, 2:]
    tf_model = np.array([pose_err(a, b) for a, b in zip(mjx_tf, pym_tf)])  # MJX vs stateless pymunk
    tf_hidden = np.array([pose_err(a, b) for a, b in zip(pym_tf, nxt)])  # stateless vs stateful pymunk
    tf_mjx = np.array([pose_err(a, b) for a, b in zip(mjx_tf, nxt)])  # MJX vs the recorded next state
    worst = int(np.argmax(tf_model[:, 0]))
    # each step by kind: the block moved (> 0.5 px in gym-pusht), and touched a wall (< 1 px from a wall
    # face before or after the step)
    wall = np.array([situation(p_rec["state"][t, 2:], p_rec["state"][t, :2], p_rec["agent_vel"][t])
                     ["wall_dist_px"] for t in range(len(p_rec["state"]))])
    at_wall = np.minimum(wall[:-1], wall[1:]) < 1.0
    moved = np.hypot(*(p_rec["state"][1:, 2:4] - p_rec["state"][:-1, 2:4]).T) > 0.5
    by_kind = {}
    for kind, mask in (("moved_free", moved & ~at_wall), ("moved_at_wall", moved & at_wall),
                       ("still_at_wall", ~moved & at_wall)):
      e = tf_model[mask, 0]
      by_kind[kind] = {"steps": int(mask.sum()), **({"median_px": float(np.median(e)),
                       "p95_px": float(np.percentile(e, 95)), "max_px": float(e.max())} if len(e) else {})}
    row = {"seed": seed, "ejax_score": float(e_score[i]), "peer_score": float(p_score[i]),
           "rerun_ejax_score": e_rec["max_reward"], "rerun_peer_score": float(p_rec["reward"].max()),
           "peer_len": len(p_rec["action"]), "ejax_len": len(e_rec["action"]),
           "closed_loop_first_1px": t_cl, "open_loop_first_1px": t_ol,
           "open_loop_err_at_peer_end_px": ol_err[-1][0],
           "tf_model_err_px_median_max": [float(np.median(tf_model[:, 0])), float(tf_model[:, 0].max())],
           "tf_model_worst_step": worst, "tf_hidden_err_px_median_max": [float(np.median(tf_hidden[:, 0])),
                                                                          float(tf_hidden[:, 0].max())],
           "tf_mjx_vs_recorded_px_median_max": [float(np.median(tf_mjx[:, 0])), float(tf_mjx[:, 0].max())],
           "steps_with_contact": int((p_rec["n_contacts"] > 0).sum()), "tf_model_err_by_kind": by_kind,
           "peer_min_wall_dist_px": float(wall.min()),
           "ejax_min_wall_dist_px": float(min(situation(x[2:], x[:2], np.zeros(2))["wall_dist_px"]
                                              for x in e_rec["state"])),
           "peer_steps_beyond_wall_1px": int((wall < -1.0).sum()),
           # the largest block displacement in one env step (0.1 s) of each closed loop, and of MJX and of
           # stateless pymunk in the teacher-forced steps
           "peer_max_block_step_px": max_move(p_rec["state"][:-1, 2:4], p_rec["state"][1:, 2:4]),
           "ejax_max_block_step_px": max_move(e_rec["state"][:-1, 2:4], e_rec["state"][1:, 2:4]),
           "tf_mjx_max_block_step_px": max_move(p_rec["state"][:-1, 2:4], mjx_tf[:, :2]),
           "tf_pymunk_max_block_step_px": max_move(p_rec["state"][:-1, 2:4], pym_tf[:, :2]),
           "sample": "given" if args.seeds else "top" if len(rows) < args.top else "random"}
    # the first step over 1 px started from state t - 1; the worst teacher-forced step starts from `worst`
    for name, s in (("closed_loop", None if t_cl is None else max(t_cl - 1, 0)),
                    ("open_loop", None if t_ol is None else max(t_ol - 1, 0)), ("tf_worst", worst)):
      if s is not None:
        row[f"{name}_situation"] = {"step": s, "n_contacts": int(p_rec["n_contacts"][s]) if s < len(
            p_rec["n_contacts"]) else None, **situation(p_rec["state"][s, 2:], p_rec["state"][s, :2],
                                                        p_rec["agent_vel"][s]),
            "tf_model_err_px": float(tf_model[s, 0]) if s < len(tf_model) else None,
            "tf_hidden_err_px": float(tf_hidden[s, 0]) if s < len(tf_hidden) else None,
            "after": situation(*(p_rec["state"][s + 1, 2:], p_rec["state"][s + 1, :2],
                                 p_rec["agent_vel"][s + 1])) if s + 1 < len(p_rec["state"]) else None}
    rows.append(row)
    print(json.dumps(row), flush=True)
  if args.out:
    pathlib.Path(args.out).write_text(json.dumps({"ckpt": args.ckpt, "per_episode": args.per_episode,
                                                  "rows": rows}, indent=1))
  return 0


if __name__ == "__main__":
  sys.exit(main())
