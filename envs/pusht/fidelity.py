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
    b = tr["block"][i]
    cog = b[:2] + np.array([-np.sin(b[2]), np.cos(b[2])]) * geometry.COG_LOCAL[1]
    mj_data.qpos[:] = [*tr["agent_pos"][i], *cog, b[2]]
    mj_data.qvel[:] = [*tr["agent_vel"][i], 0.0, 0.0, 0.0]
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
  cov = np.asarray(jax.jit(jax.vmap(geometry.coverage))(jnp.asarray(final, jnp.float32)))
  cov_ref = np.asarray(jax.jit(jax.vmap(geometry.coverage))(jnp.asarray(target, jnp.float32)))
  first_err, _ = pose_errors(first_Nx3, np.stack([demos["state"][s, 2:5] for s, _ in bounds]))
  final_err, final_ang = pose_errors(final, target)
  return {"final_err": final_err, "final_ang": final_ang, "coverage": cov, "coverage_ref": cov_ref,
          "first_err": first_err}
