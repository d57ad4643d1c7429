"""PushT geometry in JAX: block frames, keypoints and the exact T-on-T coverage.

Poses are the reference's: (x, y, angle) of the pymunk body origin, pixels, y drawn downward (the maths
does not care). The physics frame of the block is its centre of gravity, (0, 45) in the body frame.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

COG_LOCAL = (0.0, 45.0)  # mean of the bar's and the stem's centroids (unweighted: the reference's quirk)
GOAL_POSE = (256.0, 256.0, np.pi / 4)
SUCCESS_COVERAGE = 0.95

# The two rectangles of the T in the body frame, counter-clockwise in (x, y): bar then stem, as gym-pusht's
# get_vertices() order. The 8 corners are gym-pusht's "environment_state" keypoints.
T_RECTS_2x4x2 = np.array(
  [
    [[-60.0, 0.0], [60.0, 0.0], [60.0, 30.0], [-60.0, 30.0]],
    [[-15.0, 30.0], [15.0, 30.0], [15.0, 120.0], [-15.0, 120.0]],
  ]
)
T_AREA = 120.0 * 30.0 + 30.0 * 90.0  # 6300

# Diffusion Policy's 9 block keypoints (body frame), the order of the zarr's data/keypoint. DP samples them
# by farthest-point sampling on a rendered mask; these values are a least-squares fit to the released
# demonstrations (residual std 7e-6 px on 19,007 frames).
DP_KEYPOINTS_9x2 = np.array(
  [
    [9.2697865, 90.0409737],
    [-60.983472, -1.1867298],
    [60.9127557, -1.3933642],
    [-0.2705035, 25.5436251],
    [-14.0649275, 122.8158535],
    [39.0027381, 32.8574041],
    [-39.9664145, 32.7296554],
    [-16.8243443, 62.8631791],
    [23.5414611, -1.7002881],
  ]
)


def rotation(angle):
  """(..., 2, 2) rotation matrices for angles (...)."""
  c, s = jnp.cos(angle), jnp.sin(angle)
  return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def local_to_world(pose_3, points_Nx2):
  """Body-frame points -> world, for one pose (x, y, angle)."""
  return points_Nx2 @ rotation(pose_3[2]).T + pose_3[:2]


def origin_to_cog(pose_3):
  """Reference pose (body origin) -> physics pose (centre of gravity, same angle)."""
  cog_2 = local_to_world(pose_3, jnp.asarray([COG_LOCAL], pose_3.dtype))[0]
  return jnp.concatenate([cog_2, pose_3[2:]])


def cog_to_origin(cog_pose_3):
  """Physics pose (centre of gravity) -> reference pose (body origin, same angle)."""
  offset_2 = rotation(cog_pose_3[2]) @ jnp.asarray(COG_LOCAL, cog_pose_3.dtype)
  return jnp.concatenate([cog_pose_3[:2] - offset_2, cog_pose_3[2:]])


def keypoints(pose_3):
  """Diffusion Policy's 9 block keypoints in world pixels, (9, 2)."""
  return local_to_world(pose_3, jnp.asarray(DP_KEYPOINTS_9x2, pose_3.dtype))


def corners(pose_3):
  """gym-pusht's 8 T corners (bar's 4 then stem's 4) in world pixels, (8, 2)."""
  return local_to_world(pose_3, jnp.asarray(T_RECTS_2x4x2.reshape(8, 2), pose_3.dtype))


def _clip_halfplane(poly_Kx2, normal_2, offset):
  """Sutherland-Hodgman step: keep {p : p . normal <= offset}, fixed size K -> 2K.

  Every edge (prev -> cur) emits exactly two points. Where the true algorithm emits fewer, the slots get
  a duplicate or the point's projection onto the clip line; those extra points are collinear with the
  clip line between the true exit and entry points, so they add no area and clipping stays exact.
  """
  prev_Kx2 = jnp.roll(poly_Kx2, 1, axis=0)
  d_cur_K = poly_Kx2 @ normal_2 - offset
  d_prev_K = prev_Kx2 @ normal_2 - offset
  in_cur, in_prev = d_cur_K <= 0, d_prev_K <= 0
  denom_K = d_prev_K - d_cur_K
  t_K = d_prev_K / jnp.where(in_cur != in_prev, denom_K, 1.0)
  cross_Kx2 = prev_Kx2 + t_K[:, None] * (poly_Kx2 - prev_Kx2)
  proj_Kx2 = poly_Kx2 - jnp.maximum(d_cur_K, 0.0)[:, None] * normal_2
  crossing_Kx1 = (in_cur != in_prev)[:, None]
  first_Kx2 = jnp.where(crossing_Kx1, cross_Kx2, jnp.where(in_cur[:, None], poly_Kx2, proj_Kx2))
  second_Kx2 = jnp.where(in_cur[:, None], poly_Kx2, jnp.where(in_prev[:, None], cross_Kx2, proj_Kx2))
  return jnp.stack([first_Kx2, second_Kx2], 1).reshape(-1, 2)


def _shoelace(poly_Kx2):
  nxt_Kx2 = jnp.roll(poly_Kx2, -1, axis=0)
  return 0.5 * jnp.sum(poly_Kx2[:, 0] * nxt_Kx2[:, 1] - poly_Kx2[:, 1] * nxt_Kx2[:, 0])


def _box_intersection_area(poly_4x2, lo_2, hi_2):
  """Area of a convex quad intersected with the axis-aligned box [lo, hi]."""
  poly = poly_4x2
  for axis in range(2):
    normal_2 = jnp.zeros(2, poly.dtype).at[axis].set(1.0)
    poly = _clip_halfplane(poly, normal_2, hi_2[axis])
    poly = _clip_halfplane(poly, -normal_2, -lo_2[axis])
  return jnp.abs(_shoelace(poly))


def coverage(pose_3, goal_3=None):
  """area(block T intersect goal T) / area(goal T), exact (4 convex rectangle pairs, Sutherland-Hodgman).

  Computed in the goal's body frame, where the goal rectangles are axis-aligned boxes and coordinates stay
  small (float32 keeps ~1e-6 relative accuracy). The pairs never overlap: each T's two rects are disjoint.
  """
  goal_3 = jnp.asarray(GOAL_POSE if goal_3 is None else goal_3, pose_3.dtype)
  # block body frame -> world -> goal body frame: one relative pose.
  rel_angle = pose_3[2] - goal_3[2]
  rel_xy_2 = rotation(-goal_3[2]) @ (pose_3[:2] - goal_3[:2])
  rel_3 = jnp.concatenate([rel_xy_2, rel_angle[None]])
  rects_2x4x2 = jnp.asarray(T_RECTS_2x4x2, pose_3.dtype)
  area = 0.0
  for i in range(2):
    quad_4x2 = local_to_world(rel_3, rects_2x4x2[i])
    for j in range(2):
      area = area + _box_intersection_area(quad_4x2, rects_2x4x2[j, 0], rects_2x4x2[j, 2])
  return area / T_AREA


def reward_from_coverage(coverage_):
  return jnp.clip(coverage_ / SUCCESS_COVERAGE, 0.0, 1.0)
