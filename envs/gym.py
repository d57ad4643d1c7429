"""Gymnasium adapter: one MJX task as a single NumPy env (the same jitted MJX code, compiled once).

    import gymnasium, envs.gym  # registers "ejax/PushT-v0"
    env = gymnasium.make("ejax/PushT-v0", render_mode="rgb_array")   # TimeLimit 300, like gym-pusht
    obs, info = env.reset(seed=100000)   # DP's per-seed initial state (envs.pusht.seeds), legacy order
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Observations are the MJX env's obs dict as float32 NumPy arrays ("state", "keypoint", "agent_pos"). Seeding:
reset(seed=s) starts from Diffusion Policy's RandomState(s) draw, so seeds 100000.. are DP's test episodes;
without a seed, the next draw of the env's own gymnasium RNG picks the seed. render() is the JAX rasteriser
(envs.pusht.raster, jitted once per render_size) plus gym-pusht's red cross on the last action.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from envs.pusht import env as pusht_env
from envs.pusht import render as pusht_render
from envs.pusht import seeds as pusht_seeds

PUSHT_ID = "ejax/PushT-v0"


class PushTGym(gymnasium.Env):
  """gym-pusht-like single env over envs.pusht.env.PushT. Time limit: gymnasium's TimeLimit wrapper."""

  metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

  def __init__(self, render_mode: str | None = "rgb_array", render_size: int = 96, legacy: bool = True,
               **env_kwargs):
    super().__init__()
    # The MJX env's own limit stays out of the way; gymnasium's TimeLimit truncates (as gym-pusht).
    env_kwargs.setdefault("max_steps", 1 << 30)
    self.mjx_env = pusht_env.PushT(legacy=legacy, **env_kwargs)
    self.render_mode, self.render_size = render_mode, render_size
    box = lambda shape, high: spaces.Box(low=0.0, high=high, shape=shape, dtype=np.float32)
    self.observation_space = spaces.Dict({
      "state": spaces.Box(low=np.zeros(5, np.float32), dtype=np.float32,
                          high=np.array([512, 512, 512, 512, 2 * np.pi], np.float32)),
      "keypoint": box((9, 2), 512.0),  # keypoints can leave [0, 512] a little at the walls: not clipped
      "agent_pos": box((2,), 512.0),
    })
    self.action_space = spaces.Box(low=0.0, high=512.0, shape=(2,), dtype=np.float32)
    self._reset_to = jax.jit(self.mjx_env.reset_to, compiler_options=self.mjx_env.compiler_options)
    self._step = jax.jit(self.mjx_env.step, compiler_options=self.mjx_env.compiler_options)
    self._state = None
    self._last_action = None

  def _obs(self) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, np.float32) for k, v in self._state.obs.items()}

  def _info(self) -> dict[str, Any]:
    m = self._state.metrics
    return {"coverage": float(m["coverage"]), "is_success": bool(m["success"] > 0),
            "nonfinite": bool(m["nonfinite"] > 0), "max_reward": float(m["max_reward"])}

  def reset(self, *, seed: int | None = None, options: dict | None = None):
    super().reset(seed=seed)
    if options is not None and options.get("reset_to_state") is not None:
      init_5 = np.asarray(options["reset_to_state"], np.float32)
    else:
      seed = int(self.np_random.integers(0, 2**31 - 1)) if seed is None else seed
      init_5 = pusht_seeds.initial_states([seed])[0].astype(np.float32)
    self._state = self._reset_to(jnp.asarray(init_5))
    self._last_action = None
    return self._obs(), self._info()

  def step(self, action):
    if self._state is None:
      raise RuntimeError("call reset() first")
    self._last_action = np.asarray(action, np.float32)
    self._state = self._step(self._state, jnp.asarray(self._last_action))
    m = self._state.metrics
    terminated = bool(m["success"] > 0) or bool(m["nonfinite"] > 0)
    return self._obs(), float(self._state.reward), terminated, False, self._info()

  def render(self):
    if self.render_mode != "rgb_array" or self._state is None:
      return None
    # The state stays a device array: the jitted rasteriser reads it without a host round trip.
    return pusht_render.render(self._state.obs["state"], self.render_size, self._last_action)


def register() -> None:
  if PUSHT_ID not in gymnasium.registry:
    gymnasium.register(id=PUSHT_ID, entry_point=PushTGym, max_episode_steps=300)


register()
