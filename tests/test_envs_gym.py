"""The Gymnasium adapter: registration, spaces, reset/step, rgb_array rendering."""

from __future__ import annotations

import gymnasium
import numpy as np

import envs.gym  # noqa: F401  (registers ejax/PushT-v0)
from envs.pusht import seeds


def test_gym_pusht_adapter():
  env = gymnasium.make("ejax/PushT-v0", render_mode="rgb_array", disable_env_checker=True)
  assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
  assert set(env.observation_space.spaces) == {"state", "keypoint", "agent_pos"}
  assert env.spec.max_episode_steps == 300

  obs, info = env.reset(seed=100000)
  assert obs["state"].shape == (5,) and obs["keypoint"].shape == (9, 2) and obs["agent_pos"].shape == (2,)
  expected = seeds.initial_states([100000])[0]
  np.testing.assert_allclose(obs["agent_pos"], expected[:2], atol=1e-4)
  assert 0.0 <= info["coverage"] <= 1.0

  for _ in range(3):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
  assert env.observation_space.contains(obs) or np.isfinite(obs["keypoint"]).all()
  assert 0.0 <= reward <= 1.0 and not truncated and isinstance(terminated, bool)

  img = env.render()
  assert img.shape == (96, 96, 3) and img.dtype == np.uint8
  assert len(np.unique(img.reshape(-1, 3), axis=0)) > 5  # something got drawn
  env.close()


def test_render_draws_goal_block_agent():
  from envs.pusht import render

  img = render.render([100.0, 100.0, 256.0, 256.0, np.pi / 4], size=512)
  assert tuple(img[100, 100]) == render.AGENT_INNER_RGB  # rows = y
  assert tuple(img[30, 250]) == (255, 255, 255)
