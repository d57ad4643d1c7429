"""PushT top-down picture in pure JAX: (5,) state -> (size, size, 3) RGB, jittable and vmappable.

    frames_BxHxWx3 = jax.jit(jax.vmap(envs.pusht.raster.render))(state_Bx5)   # uint8, 96 x 96

Diffusion Policy's frames are a 512 x 512 drawing (rows = y) shrunk with `cv2.resize(..., INTER_LINEAR)`.
INTER_LINEAR does no area averaging: output pixel i reads the two 512-px pixels around
src = (i + 0.5) * 512 / size - 0.5 with linear weights, per axis. So we evaluate the 512-px scene only at
those taps (a (2 size)^2 grid of pixel centres, 36,864 points at 96) and blend them with the same weights:
the result is the reference's picture, not a supersampled approximation of it. Each tap's colour is an
anti-aliased composite (coverage = clip(0.5 + grow - signed_distance, 0, 1) per shape, exact Euclidean
distances to boxes and discs), in the reference's order: white, walls, goal T, block bar (fill, outline),
block stem (fill, outline), agent disc, its lighter inner disc.

Cost per frame at 96 px: 36,864 taps x ~120 flops (a 2x2 rotation, two box distances, one disc distance,
six alpha blends of 3 channels) ~ 4.5 MFLOP, plus a 4-tap blend of 9,216 x 3 outputs; no data-dependent
control flow. Walls and goal depend on no input, so under vmap XLA computes them once per batch.
Fidelity against the 25,650 recorded frames: envs/pusht/FIDELITY.md, Rendering (raster_fidelity.py).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from envs.pusht import geometry

WORLD = 512
# gym-pusht / DP colours (RGB): pygame LightGray walls, LightGreen goal, LightSlateGray block (fill lightened
# 1.2x, outline plain), RoyalBlue agent with a 1.2x-lightened inner disc.
WALL_RGB = (211.0, 211.0, 211.0)
GOAL_RGB = (144.0, 238.0, 144.0)
BLOCK_RGB = (143.0, 163.0, 184.0)
BLOCK_EDGE_RGB = (119.0, 136.0, 153.0)
AGENT_RGB = (65.0, 105.0, 225.0)
AGENT_INNER_RGB = (78.0, 126.0, 255.0)
AGENT_RADIUS, AGENT_INNER_RADIUS = 15.0, 11.0
WALL_LO, WALL_HI, WALL_HALF_WIDTH = 5.0, 506.0, 2.0  # fat segments of radius 2 along the box [5, 506]^2
EDGE_HALF_WIDTH = 2.0  # the block's outline: radius-2 fat segments on every edge of both rectangles
# Extra reach of every shape's edge, px at 512: the reference fills pixels whose centre is on the boundary
# too (pygame includes it; cv2's AA edges bleed ~0.5 px outward), so shapes look half a pixel larger than
# their exact geometry. Fitted on the recorded frames (FIDELITY.md).
GROW = 0.5

# The T's two rectangles as axis-aligned boxes in the body frame: (centre, half extents).
_BOX_CENTRES_2x2 = 0.5 * (geometry.T_RECTS_2x4x2[:, 0] + geometry.T_RECTS_2x4x2[:, 2])
_BOX_HALVES_2x2 = 0.5 * (geometry.T_RECTS_2x4x2[:, 2] - geometry.T_RECTS_2x4x2[:, 0])


@functools.lru_cache(maxsize=None)
def taps(size: int):
  """cv2 INTER_LINEAR's sampling, one axis: (grid_K, index_Sx2, weight_Sx2) as NumPy.

  grid_K: the distinct 512-px pixel centres read; output pixel s blends grid[index[s]] with weight[s].
  """
  src_S = np.maximum((np.arange(size) + 0.5) * WORLD / size - 0.5, 0.0)  # cv2 clamps the left border
  lo_S = np.floor(src_S).astype(np.int64)
  frac_S = src_S - lo_S
  pair_Sx2 = np.minimum(np.stack([lo_S, lo_S + 1], -1), WORLD - 1)
  grid_K, index = np.unique(pair_Sx2, return_inverse=True)
  weight_Sx2 = np.stack([1.0 - frac_S, frac_S], -1).astype(np.float32)
  return grid_K.astype(np.float32), index.reshape(size, 2), weight_Sx2


def _box_sdf(p_KxKx2, centre_2, half_2):
  """Exact signed Euclidean distance to an axis-aligned box (negative inside)."""
  q = jnp.abs(p_KxKx2 - centre_2) - half_2
  outside = jnp.sqrt(jnp.sum(jnp.square(jnp.maximum(q, 0.0)), -1))
  return outside + jnp.minimum(jnp.max(q, -1), 0.0)


def _cover(distance, reach):
  """Coverage of a pixel by {d <= reach}: a 1-px-wide linear ramp around the (grown) edge."""
  return jnp.clip(0.5 + GROW + reach - distance, 0.0, 1.0)[..., None]


def _over(rgb_KxKx3, alpha_KxKx1, colour):
  return rgb_KxKx3 + alpha_KxKx1 * (jnp.asarray(colour, jnp.float32) - rgb_KxKx3)


def _t_layers(rgb_KxKx3, local_KxKx2, fill, edge=None):
  """Composite a T given tap positions in its body frame: per rectangle fill then outline (DP's order)."""
  for i in range(2):
    sdf_KxK = _box_sdf(local_KxKx2, _BOX_CENTRES_2x2[i], _BOX_HALVES_2x2[i])
    rgb_KxKx3 = _over(rgb_KxKx3, _cover(sdf_KxK, 0.0), fill)
    if edge is not None:
      rgb_KxKx3 = _over(rgb_KxKx3, _cover(jnp.abs(sdf_KxK), EDGE_HALF_WIDTH), edge)
  return rgb_KxKx3


def _to_body(xy_KxKx2, pose_3):
  """World taps -> a body frame at pose (x, y, angle): R(-angle) (p - origin)."""
  c, s = jnp.cos(pose_3[2]), jnp.sin(pose_3[2])
  d = xy_KxKx2 - pose_3[:2]
  return jnp.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)


def scene_at_taps(state_5, size: int = 96):
  """(K, K, 3) float32 colours of the 512-px scene at the taps cv2 reads for a `size` output."""
  grid_K = jnp.asarray(taps(size)[0])
  # rows = y, columns = x (gym-pusht transposes pygame's x-major surface).
  xy_KxKx2 = jnp.stack(jnp.meshgrid(grid_K, grid_K, indexing="xy"), -1)
  state_5 = jnp.asarray(state_5, jnp.float32)
  rgb = jnp.full(xy_KxKx2.shape[:2] + (3,), 255.0, jnp.float32)
  centre, half = (WALL_LO + WALL_HI) / 2, (WALL_HI - WALL_LO) / 2
  wall_sdf = jnp.abs(_box_sdf(xy_KxKx2, jnp.asarray([centre, centre]), jnp.asarray([half, half])))
  rgb = _over(rgb, _cover(wall_sdf, WALL_HALF_WIDTH), WALL_RGB)
  goal_3 = jnp.asarray(geometry.GOAL_POSE, jnp.float32)
  rgb = _t_layers(rgb, _to_body(xy_KxKx2, goal_3), GOAL_RGB)
  rgb = _t_layers(rgb, _to_body(xy_KxKx2, state_5[2:5]), BLOCK_RGB, BLOCK_EDGE_RGB)
  agent_d = jnp.sqrt(jnp.sum(jnp.square(xy_KxKx2 - state_5[:2]), -1))
  rgb = _over(rgb, _cover(agent_d, AGENT_RADIUS), AGENT_RGB)
  return _over(rgb, _cover(agent_d, AGENT_INNER_RADIUS), AGENT_INNER_RGB)


def resize_taps(scene_KxKx3, size: int):
  """Blend the taps like cv2 INTER_LINEAR: rows, then columns (static gathers, 4 taps per pixel)."""
  _, index_Sx2, weight_Sx2 = taps(size)
  weight_Sx2 = jnp.asarray(weight_Sx2)
  rows_SxKx3 = jnp.einsum("sa,sakc->skc", weight_Sx2, scene_KxKx3[index_Sx2])
  return jnp.einsum("ta,stac->stc", weight_Sx2, rows_SxKx3[:, index_Sx2])


def render_float(state_5, size: int = 96) -> jax.Array:
  """(size, size, 3) float32 in [0, 255], unrounded: the frame before cv2's cast to uint8."""
  return resize_taps(scene_at_taps(state_5, size), size)


def render(state_5, size: int = 96) -> jax.Array:
  """(size, size, 3) uint8 RGB of [agent_x, agent_y, block_x, block_y, block_angle] (px, rad), rows = y."""
  return jnp.round(jnp.clip(render_float(state_5, size), 0.0, 255.0)).astype(jnp.uint8)
