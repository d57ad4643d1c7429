"""How closely the MJX PushT reproduces the reference on the 206 human demonstrations.

    python -m envs.pusht.fidelity [--zarr PATH] [--out envs/pusht/FIDELITY.md] [--no-pymunk]

(a) teacher-forced one-step block error over every recorded transition: block at the recorded pose s_t at
    rest, agent at its exact PD state, one env step with a_t, compare with s_{t+1}; reported on the "moved"
    ones (recorded block displacement > 0.5 px). MJX (jit(vmap), float32) and CPU MuJoCo (float64).
(b) the same against the stateless reference pymunk (gym-pusht) on identical inputs: the port's own model
    error.
(c) open-loop replay of every demo from its first state with the recorded actions (MJX): final coverage and
    final block error.
"""

from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import zarr

from envs.pusht import env as pusht_env
from envs.pusht import geometry, physics, seeds

DEFAULT_ZARR = pathlib.Path(__file__).resolve().parents[3] / "shared/data/pusht/pusht_cchi_v7_replay.zarr"
MOVED_PX = 0.5


# -- data ------------------------------------------------------------------------------------------
def load_demos(path) -> dict[str, np.ndarray]:
  root = zarr.open(str(path), mode="r")
  return {
    "state": np.asarray(root["data/state"][:], np.float64),
    "action": np.asarray(root["data/action"][:], np.float64),
    "episode_ends": np.asarray(root["meta/episode_ends"][:], np.int64),
  }


def episode_bounds(episode_ends) -> list[tuple[int, int]]:
  starts = np.concatenate([[0], episode_ends[:-1]])
  return list(zip(starts.tolist(), np.asarray(episode_ends).tolist(), strict=True))


def agent_pd_states(demos) -> tuple[np.ndarray, np.ndarray]:
  """Exact kinematic agent (pos, vel) at every recorded frame: the PD law from rest at each episode's first
  recorded position (host float64; reproduces the recorded agent positions to float32 storage)."""
  state, action = demos["state"], demos["action"]
  pos, vel = np.zeros_like(state[:, :2]), np.zeros_like(state[:, :2])
  for start, end in episode_bounds(demos["episode_ends"]):
    # All episodes advance together would need padding; this host loop is setup, not the simulation.
    p, v = state[start, :2].copy(), np.zeros(2)
    for t in range(start, end):
      pos[t], vel[t] = p, v
      for _ in range(physics.N_SUBSTEPS):
        p, v = physics.pd_update(p, v, action[t])
  return pos, vel


def transitions(demos) -> dict[str, np.ndarray]:
  """Inputs/targets of every within-episode transition (t, t+1)."""
  pos, vel = agent_pd_states(demos)
  idx = np.concatenate([np.arange(s, e - 1) for s, e in episode_bounds(demos["episode_ends"])])
  state = demos["state"]
  return {
    "agent_pos": pos[idx], "agent_vel": vel[idx], "block": state[idx, 2:5], "action": demos["action"][idx],
    "next_block": state[idx + 1, 2:5], "next_agent": state[idx + 1, :2],
    "moved": np.linalg.norm(state[idx + 1, 2:4] - state[idx, 2:4], axis=-1) > MOVED_PX,
  }


def pose_errors(pred_Nx3, target_Nx3) -> tuple[np.ndarray, np.ndarray]:
  """(position error px, |wrapped angle error| rad)."""
  pos = np.linalg.norm(np.asarray(pred_Nx3)[:, :2] - target_Nx3[:, :2], axis=-1)
  dang = (np.asarray(pred_Nx3)[:, 2] - target_Nx3[:, 2] + np.pi) % (2 * np.pi) - np.pi
  return pos, np.abs(dang)


# -- simulators ------------------------------------------------------------------------------------
def mjx_one_step(env: pusht_env.PushT, tr, chunk: int = 4096) -> np.ndarray:
  """Teacher-forced MJX step of every transition: jit(vmap), float32, padded to fixed-size chunks."""

  @jax.jit
  def run(agent_pos, agent_vel, block, action):
    def one(p, v, b, a):
      data = physics.set_physics_state(env._data0, p, v, b)
      return physics.block_pose(physics.step(env.mjx_model, data, a, env.n_substeps))

    return jax.vmap(one)(agent_pos, agent_vel, block, action)

  keys = ("agent_pos", "agent_vel", "block", "action")
  n, out = len(tr["block"]), []
  for i in range(0, n, chunk):
    batch = [np.asarray(tr[k][i : i + chunk], np.float32) for k in keys]
    pad = chunk - len(batch[0])
    batch = [np.concatenate([b, np.repeat(b[-1:], pad, 0)]) for b in batch]
    out.append(np.asarray(run(*batch))[: chunk - pad])
  return np.concatenate(out).astype(np.float64)


def cpu_one_step(mj_model: mujoco.MjModel, tr) -> np.ndarray:
  """Teacher-forced CPU MuJoCo (float64) step of every transition: the same model and substep order."""
  mj_data = mujoco.MjData(mj_model)
  out = np.zeros_like(tr["block"])
  for i in range(len(out)):
    physics.cpu_set_physics_state(mj_data, tr["agent_pos"][i], tr["agent_vel"][i], tr["block"][i])
    physics.cpu_step(mj_model, mj_data, tr["action"][i])
    out[i] = physics.cpu_block_pose(mj_data)
  return out


def pymunk_one_step(tr, subset=None) -> np.ndarray:
  """Stateless reference (fresh pymunk space per transition, block at rest): identical inputs."""
  from envs.pusht import reference

  ref_env = reference.make_env()
  idx = np.arange(len(tr["block"])) if subset is None else np.asarray(subset)
  out = np.zeros((len(idx), 3))
  for j, i in enumerate(idx):
    out[j] = reference.stateless_step(ref_env, tr["agent_pos"][i], tr["agent_vel"][i], tr["block"][i],
                                      tr["action"][i])[0]
  return out


def mjx_replay(env: pusht_env.PushT, demos, from_seed: bool = False) -> dict[str, np.ndarray]:
  """Open-loop replay of every demo (physics only, no freezing at success), all episodes in one vmap.

  from_seed=False: the recorded first state written as-is (angle first, agent at rest, no settling substep).
  from_seed=True: the reference's own reset from RandomState(episode index), legacy order + settling substep.
  """
  bounds = episode_bounds(demos["episode_ends"])
  lengths = np.array([e - s for s, e in bounds])
  t_max = int(lengths.max())
  act = np.stack([np.pad(demos["action"][s:e], ((0, t_max - e + s), (0, 0)), mode="edge") for s, e in bounds])
  if from_seed:
    init = seeds.initial_states(range(len(bounds)))
  else:
    init = np.stack([demos["state"][s] for s, _ in bounds])

  @jax.jit
  def run(init_Nx5, act_NxTx2):
    def one(init_5, act_Tx2):
      data = physics.write_state(env.mjx_model, env._data0, init_5, legacy=from_seed, settle=from_seed)

      def body(data, a):
        data = physics.step(env.mjx_model, data, a, env.n_substeps)
        return data, physics.block_pose(data)

      _, poses_Tx3 = jax.lax.scan(body, data, act_Tx2)
      return physics.block_pose(data), poses_Tx3

    return jax.vmap(one)(init_Nx5, act_NxTx2)

  first_Nx3, poses_NxTx3 = run(init.astype(np.float32), act.astype(np.float32))
  first_Nx3, poses_NxTx3 = np.asarray(first_Nx3, np.float64), np.asarray(poses_NxTx3, np.float64)
  # The pose after action t is recorded at t + 1; the last recorded frame is end - 1 (after action end - 2).
  final = poses_NxTx3[np.arange(len(bounds)), lengths - 2]
  target = np.stack([demos["state"][e - 1, 2:5] for _, e in bounds])
  cov_fn = jax.jit(jax.vmap(geometry.coverage))
  cov = np.asarray(cov_fn(jnp.asarray(final, jnp.float32)))
  cov_ref = np.asarray(cov_fn(jnp.asarray(target, jnp.float32)))
  # Overlap of the replayed final T with the recorded final T (area fraction; 1 = same pose).
  overlap = np.asarray(cov_fn(jnp.asarray(final, jnp.float32), jnp.asarray(target, jnp.float32)))
  first_err, _ = pose_errors(first_Nx3, np.stack([demos["state"][s, 2:5] for s, _ in bounds]))
  final_err, final_ang = pose_errors(final, target)
  return {"final_err": final_err, "final_ang": final_ang, "coverage": cov, "coverage_ref": cov_ref,
          "overlap": overlap, "first_err": first_err}


def pymunk_replay(demos) -> np.ndarray:
  """The reference replaying every demo from its recorded first state (fresh space, angle first): final
  block error per episode."""
  from envs.pusht import reference

  ref_env, errs = reference.make_env(), []
  for s, e in episode_bounds(demos["episode_ends"]):
    reference.place(ref_env, demos["state"][s, :2], np.zeros(2), demos["state"][s, 2:5])
    for t in range(s, e - 1):
      ref_env.step(demos["action"][t])
    errs.append(pose_errors(reference.block_pose(ref_env)[None], demos["state"][e - 1 : e, 2:5])[0][0])
  return np.array(errs)


# -- report ----------------------------------------------------------------------------------------
def _stats(err, ang=None) -> str:
  text = f"median {np.median(err):.4f} px, p95 {np.percentile(err, 95):.4f} px, max {np.max(err):.3f} px"
  if ang is not None:
    text += f"; angle median {np.median(ang):.5f} rad, p95 {np.percentile(ang, 95):.4f} rad"
  return text


def _replay_rows(name, r) -> list[str]:
  n, worst = len(r["final_err"]), np.argsort(r["final_err"])[-3:][::-1]
  return [
    f"- {name}: final block error {_stats(r['final_err'])}; worst episodes "
    + ", ".join(f"{i} ({r['final_err'][i]:.1f} px)" for i in worst),
    f"  - overlap with the recorded final pose > 0.8: **{int((r['overlap'] > 0.8).sum())}/{n}**;"
    f" goal coverage > 0.8: {int((r['coverage'] > 0.8).sum())}/{n} (recorded demos:"
    f" {int((r['coverage_ref'] > 0.8).sum())}/{n}); first-state error max {r['first_err'].max():.2g} px",
  ]


def report(zarr_path, with_pymunk: bool = True) -> str:
  """All the measurements, as the FIDELITY.md text."""
  import datetime
  import platform
  import time

  t_start = time.time()
  env, demos = pusht_env.PushT(), load_demos(zarr_path)
  tr = transitions(demos)
  moved = tr["moved"]
  mjx_next = mjx_one_step(env, tr)
  cpu_next = cpu_one_step(env.mj_model, tr)
  e_mjx, a_mjx = pose_errors(mjx_next, tr["next_block"])
  e_cpu, a_cpu = pose_errors(cpu_next, tr["next_block"])
  e_mc, a_mc = pose_errors(mjx_next, cpu_next)
  e_static, _ = pose_errors(tr["block"], tr["next_block"])
  replay_first, replay_seed = mjx_replay(env, demos, from_seed=False), mjx_replay(env, demos, from_seed=True)
  opt = env.mj_model.opt
  lines = [
    "# PushT MJX fidelity on the 206 human demonstrations",
    "",
    f"Command: `python -m envs.pusht.fidelity --zarr {zarr_path}`  ",
    f"Date: {datetime.date.today().isoformat()}; host CPU ({platform.machine()}, jax backend "
    f"{jax.default_backend()}), jax {jax.__version__}, mujoco/mjx {mujoco.__version__}; MJX in float32 under"
    f" jit(vmap); Newton {opt.iterations} iterations / {opt.ls_iterations} line-search;"
    " run time {runtime} s.",
    "",
    f"## (a) Teacher-forced one step: {moved.sum()} moved of {len(moved)} transitions",
    "Targets: median <= 0.2 px, p95 <= 0.6 px, angle median <= 0.001 rad (moved transitions).",
    "",
    f"- **MJX**: {_stats(e_mjx[moved], a_mjx[moved])}",
    f"- CPU MuJoCo (float64, same model and substep order): {_stats(e_cpu[moved], a_cpu[moved])}",
    f"- MJX vs CPU MuJoCo, all transitions: {_stats(e_mc, a_mc)}",
    f"- MJX, all transitions: {_stats(e_mjx, a_mjx)}",
    f"- baseline \"block never moves\" (moved): {_stats(e_static[moved])}",
  ]
  if with_pymunk:
    ref_next = pymunk_one_step(tr)
    e_ref, a_ref = pose_errors(ref_next, tr["next_block"])
    e_mr, a_mr = pose_errors(mjx_next, ref_next)
    lines += [
      f"- reference pymunk itself, stateless (moved): {_stats(e_ref[moved], a_ref[moved])}. The floor:"
      " the recorded states lack the block velocity pending from the previous contact solve.",
      "",
      "## (b) MJX vs the stateless reference pymunk (gym-pusht 0.1.8) on identical inputs",
      "Targets: median <= 0.05 px, p95 <= 0.1 px (moved transitions).",
      "",
      f"- **moved**: {_stats(e_mr[moved], a_mr[moved])}",
      f"- all transitions: {_stats(e_mr, a_mr)}",
    ]
  lines += [
    "",
    "## (c) Open-loop replay of every demo with its recorded actions (MJX, all 206 in one vmap)",
    "Targets: >= 204/206 end with coverage > 0.8, final block error median <= 0.1 px.",
    "",
    "\"Coverage\" is read as the overlap of the replayed final T with the recorded final T (area fraction,",
    "as the goal coverage but with the recorded final pose as the goal; the reference replay: 206/206).",
    "Goal coverage itself cannot be the target: the demos end near, not on, the goal, and only"
    f" {int((replay_first['coverage_ref'] > 0.8).sum())}/206 recorded final states have goal coverage > 0.8.",
    "",
  ]
  lines += _replay_rows("**from the recorded first state** (angle first, agent at rest, no settling substep)",
                        replay_first)
  lines += _replay_rows("from DP's reset of RandomState(episode index) (legacy order + settling substep)",
                        replay_seed)
  if with_pymunk:
    ref_err = pymunk_replay(demos)
    lines.append(f"- reference pymunk from the recorded first state: final block error {_stats(ref_err)}")
  return ("\n".join(lines) + "\n").replace("{runtime}", f"{time.time() - t_start:.0f}")


def main(argv=None) -> None:
  import argparse

  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--zarr", default=str(DEFAULT_ZARR))
  parser.add_argument("--out", default=str(pathlib.Path(__file__).with_name("FIDELITY.md")))
  parser.add_argument("--no-pymunk", action="store_true", help="skip the gym-pusht comparisons")
  parser.add_argument("--notes", default=None, help="a markdown file appended as discussion")
  args = parser.parse_args(argv)
  text = report(args.zarr, with_pymunk=not args.no_pymunk)
  if args.notes:
    text += "\n" + pathlib.Path(args.notes).read_text()
  print(text)
  out = pathlib.Path(args.out)
  # The Rendering section belongs to envs.pusht.raster_fidelity (another, slower measurement): keep it.
  old = out.read_text() if out.exists() else ""
  keep = old[old.find("## Rendering"):] if "## Rendering" in old else ""
  out.write_text(text + ("\n" + keep if keep else ""))


if __name__ == "__main__":
  main()
