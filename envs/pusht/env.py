"""PushT (Diffusion Policy / gym-pusht) on MuJoCo MJX, in the original's pixel units.

    env = envs.pusht.env.PushT(max_steps=300)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, 4096))
    state = jax.jit(jax.vmap(env.step))(state, actions_Bx2)        # absolute agent targets, px

    # Diffusion Policy's test episodes (seeds 100000, 100001, ...), bit-for-bit the reference's draws:
    init_Nx5 = envs.pusht.seeds.initial_states(envs.pusht.seeds.dp_test_seeds(50))
    state = jax.jit(jax.vmap(env.reset_to))(init_Nx5)              # legacy write order, as DP's test env

obs: "state" (5,) [agent_x, agent_y, block_x, block_y, block_angle in [0, 2pi)], "keypoint" (9, 2) DP's block
keypoints, "agent_pos" (2,); with `pixels=True` also "pixels" (96, 96, 3) uint8, the recorded frames' picture
(envs.pusht.raster, computed from the state inside reset/step).
reward = clip(coverage / 0.95, 0, 1); done on coverage > 0.95, at `max_steps` steps, or when the physics
turns non-finite (then the last finite state is kept and metrics["nonfinite"] = 1).
A done state is frozen: `step` returns it unchanged (reward included), so sum rewards with a `done` mask or
use metrics["max_reward"] (DP's per-episode score). Max metrics count the states that `step` returned.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs import base
from envs.pusht import geometry, physics, raster, seeds


class PushT:
  """PushT task. Pure functions of arrays and keys; vmap/jit/scan them from outside.

  Args:
    max_steps: episode time limit in env steps (DP evaluates 300; gym-pusht's TimeLimit is 300 too).
    n_substeps: physics substeps per env step (reference: 10 at dt 0.01, 10 Hz control).
    legacy: default state-write order of reset/reset_to (True = position then angle, DP's test envs and
      gym-pusht; False = angle then position, the order the demonstrations replay exactly in).
    solver_iterations, ls_iterations: MJX Newton budget (under vmap its loop always runs them all). The
      contact problem (<= 3 active contacts, 5 dofs) matches 100 iterations to 0.001 px from 3 / 4 on;
      2 iterations leave a few transitions unconverged by up to 5 px (FIDELITY.md). More
      costs GPU time for nothing.
    pixels: add obs["pixels"], the (pixel_size, pixel_size, 3) uint8 frame of the state (~4.5 MFLOP a frame at
      96 px, envs.pusht.raster); off, nothing is rendered.
    pixel_size: side of that frame (Diffusion Policy's image policy: 96).
  """

  def __init__(
    self,
    max_steps: int = 300,
    n_substeps: int = physics.N_SUBSTEPS,
    legacy: bool = True,
    solver_iterations: int = 4,
    ls_iterations: int = 4,
    pixels: bool = False,
    pixel_size: int = 96,
  ):
    self.max_steps = int(max_steps)
    self.n_substeps = int(n_substeps)
    self.legacy = bool(legacy)
    self.mj_model = physics.load_mj_model(iterations=solver_iterations, ls_iterations=ls_iterations)
    self.mjx_model = mjx.put_model(self.mj_model)
    self._data0 = mjx.make_data(self.mjx_model)
    self.action_size = 2
    self.pixels, self.pixel_size = bool(pixels), int(pixel_size)
    self.observation_shapes = {"state": (5,), "keypoint": (9, 2), "agent_pos": (2,)}
    if self.pixels:
      self.observation_shapes["pixels"] = (self.pixel_size, self.pixel_size, 3)

  @property
  def compiler_options(self) -> dict:
    """XLA options for jitting this env's graphs (envs.base.compiler_options: legacy emitters on CPU)."""
    return base.compiler_options()

  # what ejax.diagnose labels and maps: the initial-state vector's columns, the block's start, the scene
  initial_state_names = ("agent_x", "agent_y", "block_x", "block_y", "block_angle")
  workspace = (0.0, 512.0)
  goal_position = geometry.GOAL_POSE[:2]
  map_y_down = True  # image rows, as the env renders
  map_units = "px"

  @staticmethod
  def start_positions(init_states_Nx5) -> np.ndarray:
    """Where the block starts, (N, 2) px."""
    return np.asarray(init_states_Nx5)[:, 2:4]

  @staticmethod
  def start_angles(init_states_Nx5) -> np.ndarray:
    """The block's start angle, (N,) rad."""
    return np.asarray(init_states_Nx5)[:, 4]

  @staticmethod
  def trace_features(initial_Nx5, states_TxNx5, length_N) -> dict[str, np.ndarray]:
    """What each recorded episode did (host side, over its steps until done): how far the block got from
    its start (px) and turned (rad), how far the agent travelled (px), and the block's closest approach
    to the goal position (px). A block that never moved was never pushed."""
    states = np.concatenate([np.asarray(initial_Nx5)[None], np.asarray(states_TxNx5)], 0)  # (T+1, N, 5)
    live_TxN = np.arange(states.shape[0])[:, None] <= np.asarray(length_N)[None, :]
    start = states[:1]
    moved = np.where(live_TxN, np.hypot(*(states[..., 2:4] - start[..., 2:4]).transpose(2, 0, 1)), 0)
    turned = np.where(live_TxN, np.abs(states[..., 4] - start[..., 4]), 0)
    step = np.hypot(*np.diff(states[..., :2], axis=0).transpose(2, 0, 1)) * live_TxN[1:]
    goal = np.hypot(states[..., 2] - geometry.GOAL_POSE[0], states[..., 3] - geometry.GOAL_POSE[1])
    return {"block_moved_px": moved.max(0), "block_turned_rad": turned.max(0),
            "agent_travel_px": step.sum(0), "block_goal_min_px": np.where(live_TxN, goal, np.inf).min(0)}

  # -- reset ---------------------------------------------------------------------------------------
  def sample_initial_state(self, key) -> jax.Array:
    """The reference's reset distribution (DP): integer agent xy in [50, 450), integer block xy in
    [100, 400), angle = N(0, 1) * 2 pi - pi (DP's `rs.randn()`; it wraps to ~uniform)."""
    key_agent, key_block, key_angle = jax.random.split(key, 3)
    agent_2 = jax.random.randint(key_agent, (2,), 50, 450).astype(jnp.float32)
    block_2 = jax.random.randint(key_block, (2,), 100, 400).astype(jnp.float32)
    angle_1 = jax.random.normal(key_angle, (1,)) * 2 * jnp.pi - jnp.pi
    return jnp.concatenate([agent_2, block_2, angle_1])

  @staticmethod
  def initial_states(num: int, seed_start: int = seeds.DP_TEST_START_SEED) -> np.ndarray:
    """Diffusion Policy's test episodes: seeds seed_start, seed_start + 1, ... (host-side RandomState)."""
    return seeds.initial_states(seeds.dp_test_seeds(num, seed_start)).astype(np.float32)

  def episode_results(self, state: base.State) -> dict[str, jax.Array]:
    """Per-episode outputs of a final (batched) state: max reward (DP's mean_score averages it), success
    (coverage ever > 0.95), final coverage, length, non-finite flag."""
    return {
        "max_reward": state.metrics["max_reward"],
        "success": (state.metrics["max_coverage"] > 0.95).astype(jnp.float32),
        "final_coverage": state.metrics["coverage"],
        "length": state.info["steps"],
        "nonfinite": state.metrics["nonfinite"],
    }

  def reset(self, key) -> base.State:
    return self.reset_to(self.sample_initial_state(key))

  @staticmethod
  def render_state(state_5, size: int = 256) -> np.ndarray:
    """A video frame (size, size, 3) uint8 of a recorded ``obs["state"]`` (host side, gym-pusht's look)."""
    from envs.pusht import render
    return render.render(state_5, size)

  def reset_to(self, init_state_5, legacy: bool | None = None, settle: bool = True) -> base.State:
    """Start an episode from (agent_x, agent_y, block_x, block_y, block_angle) as the reference's
    `_set_state`: write order `legacy` (default: the constructor's), then one settling substep."""
    legacy = self.legacy if legacy is None else legacy
    data = physics.write_state(self.mjx_model, self._data0, init_state_5, legacy=legacy, settle=settle)
    return self._start(data)

  def reset_to_physics(self, agent_pos_2, agent_vel_2, block_pose_3) -> base.State:
    """Start from an exact mid-episode state (agent moving, block at rest at its origin pose), no substep:
    teacher forcing on recorded states."""
    data = physics.set_physics_state(self._data0, agent_pos_2, agent_vel_2, block_pose_3)
    data = mjx.forward(self.mjx_model, data)
    return self._start(data)

  def _start(self, data: mjx.Data) -> base.State:
    obs = self._observe(data)
    coverage = geometry.coverage(physics.block_pose(data))
    zero = jnp.zeros((), jnp.float32)
    metrics = {
      "reward": zero,
      "coverage": coverage.astype(jnp.float32),
      "success": zero,
      "max_coverage": zero,
      "max_reward": zero,
      "nonfinite": zero,
    }
    info = {"steps": jnp.zeros((), jnp.int32), "truncated": jnp.zeros((), bool)}
    return base.State(data=data, obs=obs, reward=zero, done=jnp.zeros((), bool), metrics=metrics, info=info)

  # -- step ----------------------------------------------------------------------------------------
  def step(self, state: base.State, action_2) -> base.State:
    action_2 = jnp.asarray(action_2, jnp.float32)
    data = physics.step(self.mjx_model, state.data, action_2, self.n_substeps)
    finite = physics.is_finite(data)
    data = jax.tree_util.tree_map(lambda new, old: jnp.where(finite, new, old), data, state.data)
    coverage = geometry.coverage(physics.block_pose(data)).astype(jnp.float32)
    success = finite & (coverage > geometry.SUCCESS_COVERAGE)
    reward = jnp.where(finite, geometry.reward_from_coverage(coverage), 0.0).astype(jnp.float32)
    steps = state.info["steps"] + 1
    truncated = steps >= self.max_steps
    metrics = {
      "reward": reward,
      "coverage": coverage,
      "success": success.astype(jnp.float32),
      "max_coverage": jnp.maximum(state.metrics["max_coverage"], coverage),
      "max_reward": jnp.maximum(state.metrics["max_reward"], reward),
      "nonfinite": jnp.maximum(state.metrics["nonfinite"], (~finite).astype(jnp.float32)),
    }
    new = base.State(
      data=data,
      obs=self._observe(data),
      reward=reward,
      done=success | truncated | ~finite,
      metrics=metrics,
      info={"steps": steps, "truncated": truncated & ~success & finite},
    )
    return base.freeze_where(state.done, state, new)

  # -- observations --------------------------------------------------------------------------------
  def _observe(self, data: mjx.Data) -> dict[str, jax.Array]:
    pose_3 = physics.block_pose(data)
    agent_2 = physics.agent_pos(data)
    wrapped_3 = pose_3.at[2].set(jnp.mod(pose_3[2], 2 * np.pi))
    obs = {
      "state": jnp.concatenate([agent_2, wrapped_3]),
      "keypoint": geometry.keypoints(pose_3),
      "agent_pos": agent_2,
    }
    if self.pixels:
      obs["pixels"] = raster.render(obs["state"], self.pixel_size)
    return obs
