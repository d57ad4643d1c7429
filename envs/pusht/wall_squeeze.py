"""PushT wall squeeze: the pusher drives the block into a wall; per-step block displacement in the MJX port's
physics (CPU MuJoCo twin, optionally MJX) vs the reference pymunk (gym-pusht), same states, same actions.

    python -m envs.pusht.wall_squeeze [--mjx] [--wall-impedance D] [--out FILE]

Cases (4 walls x 6 angles x 2 pushes = 48): the block at rest with its outermost corner at a wall face (on
it, 1 px off, 1 or 3 px inside: one per wall), the agent at rest 40 px from the block on the far side, then
a fixed action sequence whose target runs toward and past the wall (20 or 40 px a step, slightly oblique).
The agent is kinematic, so both simulators see the same agent path and the same actions whatever the block
does. Reported, over all env steps of all cases:
  rollout: each simulator runs its own 12-step rollout of every case;
  teacher-forced: from each state of pymunk's rollout (agent position and velocity, block at rest), one step
  of each simulator (identical inputs, pymunk stateless as in envs/pusht/fidelity.py).
--wall-impedance D overrides the block-wall contacts' solimp impedance (pusht.xml's wall_contact class:
0.99; 0.9999, the default of every other contact, is the scene before the squeeze fix).
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np

from envs.pusht import fidelity, geometry, physics

N_STEPS = 12
ANGLES = np.arange(6) * (2 * np.pi / 6) + 0.2
PUSHES = ((20.0, 0.2, -10.0), (40.0, -0.2, 10.0))  # (px per step, slope along the wall, agent offset px)
# Per wall: the outermost corner's distance to the wall face (< 0: inside it, as closed loops get there) and
# a shift of the agent's line, so the four walls are four different sets of cases.
WALL_GAPS, WALL_SHIFTS = (0.0, 1.0, -1.0, -3.0), (0.0, 8.0, -8.0, 16.0)
CENTRE = (physics.WALL_LO + physics.WALL_HI) / 2  # a quarter turn about it maps walls onto walls


def corners_np(pose_3) -> np.ndarray:
  """``geometry.corners`` in float64 NumPy (the jnp version runs in float32, which moves the cases)."""
  c, s = np.cos(pose_3[2]), np.sin(pose_3[2])
  return geometry.T_RECTS_2x4x2.reshape(8, 2) @ np.array([[c, -s], [s, c]]).T + np.asarray(pose_3[:2])


def _turn(points_Nx2, k):
  """Quarter turns (k) about the arena centre."""
  p = np.asarray(points_Nx2, np.float64) - CENTRE
  for _ in range(k):
    p = np.stack([-p[..., 1], p[..., 0]], -1)
  return p + CENTRE


def squeeze_cases() -> list[dict]:
  """Left-wall cases turned onto each of the four walls. Each: start (agent_2, block pose_3), actions
  (T, 2)."""
  cases = []
  for k in range(4):
    for angle in ANGLES:
      for step_px, slope, offset in PUSHES:
        pose = np.array([0.0, 0.0, angle])
        cog = geometry.COG_LOCAL[1] * np.array([-np.sin(angle), np.cos(angle)])
        pose[:2] = np.array([0.0, CENTRE]) - cog  # cog at the arena's mid height
        pose[0] += physics.WALL_LO + WALL_GAPS[k] - corners_np(pose)[:, 0].min()  # outermost corner
        agent = np.array([corners_np(pose)[:, 0].max() + 15.0 + 40.0, CENTRE + offset + WALL_SHIFTS[k]])
        t = np.arange(1, N_STEPS + 1)[:, None]
        actions = agent + t * step_px * np.array([-1.0, slope])
        cog_w = _turn(pose[:2] + cog, k)
        angle_w = angle + k * np.pi / 2
        pose_w = np.array([*(cog_w - geometry.COG_LOCAL[1] * np.array([-np.sin(angle_w), np.cos(angle_w)])),
                           angle_w])
        cases.append({"wall": k, "angle": float(angle), "step_px": step_px, "slope": slope,
                      "agent": _turn(agent, k), "block": pose_w, "actions": _turn(actions, k)})
  return cases


# -- simulators ------------------------------------------------------------------------------------
def pymunk_rollout(ref_env, case) -> dict:
  """Stateful reference rollout: block poses (T+1, 3), agent (pos, vel) before each step (T, 2)."""
  from envs.pusht import reference

  reference.place(ref_env, case["agent"], (0.0, 0.0), case["block"])
  poses, pos, vel = [reference.block_pose(ref_env)], [], []
  for a in case["actions"]:
    p, v = reference.agent_state(ref_env)
    pos.append(p), vel.append(v)
    ref_env.step(np.asarray(a, np.float64))
    poses.append(reference.block_pose(ref_env))
  return {"block": np.array(poses), "agent_pos": np.array(pos), "agent_vel": np.array(vel)}


def cpu_rollout(mj_model, case) -> np.ndarray:
  mj_data = mujoco.MjData(mj_model)
  physics.cpu_set_physics_state(mj_data, case["agent"], (0.0, 0.0), case["block"])
  poses = [np.array(case["block"], np.float64)]
  for a in case["actions"]:
    physics.cpu_step(mj_model, mj_data, a)
    poses.append(physics.cpu_block_pose(mj_data))
  return np.array(poses)


def mjx_rollouts(mj_model, cases) -> np.ndarray:
  """All cases' rollouts in one jit(vmap) of the MJX physics (float32): (N, T+1, 3)."""
  import jax
  import jax.numpy as jnp
  from mujoco import mjx

  mjx_model = mjx.put_model(mj_model)
  data0 = mjx.make_data(mjx_model)

  @jax.jit
  def run(agent_Nx2, block_Nx3, actions_NxTx2):
    def one(agent_2, block_3, actions_Tx2):
      data = physics.set_physics_state(data0, agent_2, jnp.zeros(2), block_3)

      def body(data, a):
        data = physics.step(mjx_model, data, a)
        return data, physics.block_pose(data)

      _, poses = jax.lax.scan(body, data, actions_Tx2)
      return jnp.concatenate([block_3[None], poses])

    return jax.vmap(one)(agent_Nx2, block_Nx3, actions_NxTx2)

  stack = [np.stack([c[k] for c in cases]).astype(np.float32) for k in ("agent", "block", "actions")]
  return np.asarray(run(*stack), np.float64)


# -- report ----------------------------------------------------------------------------------------
def displacements(poses_TxN3) -> np.ndarray:
  """Per-step block origin displacement (px) of a (T+1, 3) pose sequence."""
  return np.linalg.norm(np.diff(poses_TxN3[:, :2], axis=0), axis=-1)


def stats(d) -> dict:
  d = np.asarray(d).ravel()
  return {"max": float(d.max()), "p99": float(np.percentile(d, 99)), "p95": float(np.percentile(d, 95)),
          "median": float(np.median(d)), "steps_over_60px": int((d > 60).sum()), "steps": int(d.size)}


def load_model(wall_impedance: float | None = None) -> mujoco.MjModel:
  """The env's scene and solver budget (PushT's defaults), optionally with another block-wall impedance."""
  mj_model = physics.load_mj_model(iterations=4, ls_iterations=4)
  if wall_impedance is not None:
    for name in ("wall_x", "wall_y", *(f"hull{i}" for i in range(6))):
      mj_model.geom(name).solimp[:2] = wall_impedance
  return mj_model


def measure(mj_model=None, with_mjx: bool = False, cases=None) -> dict:
  """Per-step displacement stats of every simulator on the squeeze cases (see the module doc)."""
  mj_model = load_model() if mj_model is None else mj_model
  from envs.pusht import reference

  cases = squeeze_cases() if cases is None else cases
  ref_env = reference.make_env()
  roll = {"pymunk": [], "mujoco_cpu": []}
  refs = [pymunk_rollout(ref_env, case) for case in cases]
  for case, ref in zip(cases, refs):
    roll["pymunk"].append(displacements(ref["block"]))
    roll["mujoco_cpu"].append(displacements(cpu_rollout(mj_model, case)))
  # teacher forcing: every step of pymunk's rollouts as one batch of transitions, through fidelity's steppers
  tr = {"agent_pos": np.concatenate([r["agent_pos"] for r in refs]),
        "agent_vel": np.concatenate([r["agent_vel"] for r in refs]),
        "block": np.concatenate([r["block"][:-1] for r in refs]),
        "action": np.concatenate([c["actions"] for c in cases])}
  p_ref, p_cpu = fidelity.pymunk_one_step(tr), fidelity.cpu_one_step(mj_model, tr)
  tf = {"pymunk": np.linalg.norm(p_ref[:, :2] - tr["block"][:, :2], axis=-1),
        "mujoco_cpu": np.linalg.norm(p_cpu[:, :2] - tr["block"][:, :2], axis=-1),
        "pymunk_vs_mujoco_cpu": np.linalg.norm(p_ref[:, :2] - p_cpu[:, :2], axis=-1)}
  if with_mjx:
    roll["mjx"] = [displacements(p) for p in mjx_rollouts(mj_model, cases)]
  per_case_max = {k: np.array([d.max() for d in v]) for k, v in roll.items()}
  return {
    "cases": len(cases), "steps_per_case": N_STEPS,
    "rollout": {k: stats(np.concatenate(v)) for k, v in roll.items()},
    "rollout_case_max_median": {k: float(np.median(v)) for k, v in per_case_max.items()},
    "teacher_forced": {k: stats(v) for k, v in tf.items()},
  }


def format_report(result: dict) -> str:
  lines = [f"{result['cases']} squeeze cases x {result['steps_per_case']} env steps; block displacement per"
           " env step (px)"]
  for part in ("rollout", "teacher_forced"):
    for name, s in result[part].items():
      lines.append(f"  {part:15s} {name:22s} max {s['max']:7.1f}  p99 {s['p99']:6.1f}  p95 {s['p95']:6.1f}"
                   f"  median {s['median']:5.1f}  steps > 60 px: {s['steps_over_60px']}/{s['steps']}")
  return "\n".join(lines)


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--mjx", action="store_true", help="also roll the cases out in MJX (jit(vmap))")
  parser.add_argument("--wall-impedance", type=float, default=None, help="block-wall solimp d (xml: 0.99)")
  parser.add_argument("--out", default=None, help="write the figures as JSON")
  args = parser.parse_args(argv)
  mj_model = load_model(args.wall_impedance)
  print("block-wall impedance:", mj_model.geom("wall_x").solimp[:2].tolist())
  result = measure(mj_model, with_mjx=args.mjx)
  print(format_report(result))
  if args.out:
    with open(args.out, "w") as f:
      json.dump(result, f, indent=1)


if __name__ == "__main__":
  main()
