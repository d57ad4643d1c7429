"""Thin helpers around the reference gym-pusht (pymunk), a test/fidelity-only dependency.

Import fails with ImportError when gym-pusht is not installed; nothing in the env itself needs it.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
from gym_pusht.envs import pusht as _pusht  # noqa: E402


def make_env(obs_type: str = "state") -> "_pusht.PushTEnv":
  """The bare reference env (no TimeLimit / checker wrappers), reset once."""
  env = _pusht.PushTEnv(obs_type=obs_type, render_mode="rgb_array")
  env.reset(seed=0)
  return env


def reset_to(env, state_5) -> np.ndarray:
  """The reference's own reset to a state (legacy write order + one substep); returns its state obs."""
  obs, _ = env.reset(options={"reset_to_state": np.asarray(state_5, np.float64)})
  return np.asarray(obs, np.float64)


def place(env, agent_pos_2, agent_vel_2, block_pose_3) -> None:
  """Fresh space (no cached contact impulses), agent with velocity, block at rest at its origin pose."""
  env._setup()
  env.agent.position = tuple(float(v) for v in agent_pos_2)
  env.agent.velocity = tuple(float(v) for v in agent_vel_2)
  env.block.angle = float(block_pose_3[2])  # angle before position: the origin lands exactly
  env.block.position = (float(block_pose_3[0]), float(block_pose_3[1]))
  env.block.velocity = (0.0, 0.0)
  env.block.angular_velocity = 0.0


def block_pose(env) -> np.ndarray:
  return np.array([env.block.position.x, env.block.position.y, env.block.angle])


def agent_state(env) -> tuple[np.ndarray, np.ndarray]:
  return np.array(env.agent.position), np.array(env.agent.velocity)


def stateless_step(env, agent_pos_2, agent_vel_2, block_pose_3, action_2):
  """One reference env step from an exact state with the block at rest: (block pose, agent pos, agent vel)."""
  place(env, agent_pos_2, agent_vel_2, block_pose_3)
  env.step(np.asarray(action_2, np.float64))
  pos, vel = agent_state(env)
  return block_pose(env), pos, vel


def coverage(env, block_pose_3) -> float:
  """The reference's shapely coverage of a block pose."""
  env.block.angle = float(block_pose_3[2])
  env.block.position = (float(block_pose_3[0]), float(block_pose_3[1]))
  return float(env._get_coverage())
