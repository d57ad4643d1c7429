"""envs.pusht.raster: matches the recorded frames, jit/vmap once, anti-aliased edges, the env's pixels obs."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import zarr
from conftest import env_jit

from envs.pusht import env as pusht_env
from envs.pusht import raster, render


def test_matches_recorded_frames(pusht_zarr):
  root = zarr.open(str(pusht_zarr), mode="r")
  idx = np.linspace(0, root["data/state"].shape[0] - 1, 50).astype(int)
  state_Nx5 = np.asarray(root["data/state"][:][idx], np.float32)
  frames_Nx96x96x3 = np.stack([np.asarray(root["data/img"][i], np.float32) for i in idx])
  ours = np.asarray(jax.jit(jax.vmap(raster.render))(jnp.asarray(state_Nx5)), np.float32)
  mae_N = np.abs(ours - frames_Nx96x96x3).mean((1, 2, 3))
  # The task's target is 6; the rasteriser reaches ~0.25 (FIDELITY.md), so 1.0 catches a real regression
  # (a flipped axis or a half-pixel shift costs > 1).
  assert mae_N.mean() <= 1.0 and mae_N.max() <= 6.0, (mae_N.mean(), mae_N.max())


def test_shape_dtype_and_one_trace():
  @jax.jit
  @chex.assert_max_traces(n=1)
  def batch_render(state_Bx5):
    return jax.vmap(raster.render)(state_Bx5)

  state_Bx5 = jnp.asarray([[100.0, 100.0, 256.0, 256.0, 0.3], [400.0, 300.0, 200.0, 150.0, 2.0]])
  out = batch_render(state_Bx5)
  batch_render(state_Bx5 + 1.0)  # new values, same shapes: no retrace
  assert out.shape == (2, 96, 96, 3) and out.dtype == jnp.uint8
  assert not np.array_equal(np.asarray(out[0]), np.asarray(out[1]))
  assert raster.render_float(state_Bx5[0]).dtype == jnp.float32


def test_identity_size_draws_reference_colours():
  # At 512 px the taps are the pixel centres themselves (weights 1, 0): colours are the drawing's own.
  img = np.asarray(raster.render(jnp.asarray([100.0, 100.0, 400.0, 120.0, 0.0]), size=512))
  assert tuple(img[100, 100]) == render.AGENT_INNER_RGB  # rows = y, columns = x
  assert tuple(img[100, 113]) == render.AGENT_RGB  # between the inner (11) and outer (15) radius
  assert tuple(img[135, 400]) == render.BLOCK_RGB  # inside the bar, away from its outline
  assert tuple(img[120, 400]) == render.BLOCK_EDGE_RGB  # on the bar's top edge (y = block y)
  assert tuple(img[5, 250]) == render.WALL_RGB
  assert tuple(img[256, 256]) == render.GOAL_RGB
  assert tuple(img[30, 250]) == (255, 255, 255)


def test_anti_aliased_edge_blends():
  # Agent centre at x = 99.5: the pixel at x = 115 is 15.5 px away, on the (grown) edge, half covered.
  img = np.asarray(raster.render_float(jnp.asarray([99.5, 100.0, 400.0, 400.0, 0.0]), size=512))
  half = 0.5 * (255.0 + np.asarray(raster.AGENT_RGB))
  np.testing.assert_allclose(img[100, 115], half, atol=1.0)
  # At 96 px the agent's rim gives colours strictly between white and RoyalBlue.
  small = np.asarray(raster.render(jnp.asarray([99.5, 100.0, 400.0, 400.0, 0.0])), np.float32)
  blue = np.all(small == np.asarray(raster.AGENT_RGB), -1) | np.all(small == raster.AGENT_INNER_RGB, -1)
  white = np.all(small == 255.0, -1)
  rim = ~blue & ~white & (np.abs(np.arange(96)[:, None] - 18.75) < 5) & (np.abs(np.arange(96) - 18.6) < 5)
  assert rim.sum() >= 4


def test_env_pixels_obs_equals_render():
  env = pusht_env.PushT(pixels=True)
  assert env.observation_shapes["pixels"] == (96, 96, 3)
  state = env_jit(env, env.reset_to)(jnp.asarray([120.0, 300.0, 250.0, 250.0, 0.5]))
  pixels = np.asarray(state.obs["pixels"])
  assert pixels.shape == (96, 96, 3) and pixels.dtype == np.uint8
  np.testing.assert_array_equal(pixels, np.asarray(raster.render(state.obs["state"])))
  # Off by default: the other keys are unchanged and no frame is made.
  assert "pixels" not in jax.eval_shape(pusht_env.PushT().reset_to, jnp.zeros(5)).obs
  assert set(state.obs) == {"state", "keypoint", "agent_pos", "pixels"}


def test_host_render_marks_the_action():
  plain = render.render([100.0, 100.0, 256.0, 256.0, 0.0], size=96)
  marked = render.render([100.0, 100.0, 256.0, 256.0, 0.0], size=96, action_2=[300.0, 400.0])
  assert plain.dtype == np.uint8 and plain.shape == (96, 96, 3)
  assert tuple(marked[75, 56]) == (255, 0, 0) and tuple(plain[75, 56]) != (255, 0, 0)
