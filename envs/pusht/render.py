"""Top-down PushT picture with OpenCV (NumPy, host side): goal T, block T, agent circle, like gym-pusht."""

from __future__ import annotations

import cv2
import numpy as np

from envs.pusht import geometry

# gym-pusht's colours (RGB): LightGreen goal, LightSlateGray block lightened 1.2x, RoyalBlue agent.
GOAL_RGB = (144, 238, 144)
BLOCK_RGB = (143, 163, 184)
BLOCK_EDGE_RGB = (119, 136, 153)
AGENT_RGB = (65, 105, 225)
AGENT_INNER_RGB = (78, 126, 255)
WALL_RGB = (211, 211, 211)
WORLD = 512


def _t_polygons(pose_3):
  c, s = np.cos(pose_3[2]), np.sin(pose_3[2])
  rot_2x2 = np.array([[c, -s], [s, c]])
  return [rect_4x2 @ rot_2x2.T + pose_3[:2] for rect_4x2 in geometry.T_RECTS_2x4x2]


def render(state_5, size: int = 96, action_2=None) -> np.ndarray:
  """(size, size, 3) uint8 RGB of [agent_x, agent_y, block_x, block_y, block_angle] (rows = y, as gym-pusht).

  Drawn at 512 x 512 and resized (INTER_LINEAR) like the reference; `action_2` adds its red cross marker.
  """
  state_5 = np.asarray(state_5, np.float64)
  img = np.full((WORLD, WORLD, 3), 255, np.uint8)
  shift = 4  # sub-pixel precision for cv2 drawing
  scale = 1 << shift

  def poly(points_Nx2, color, fill=True):
    pts = np.round(points_Nx2 * scale).astype(np.int32)[None]
    if fill:
      cv2.fillPoly(img, pts, color, lineType=cv2.LINE_AA, shift=shift)
    else:
      cv2.polylines(img, pts, True, color, thickness=2, lineType=cv2.LINE_AA, shift=shift)

  for edge in ([5, 5, 506, 5], [506, 5, 506, 506], [506, 506, 5, 506], [5, 506, 5, 5]):
    cv2.line(img, tuple(edge[:2]), tuple(edge[2:]), WALL_RGB, thickness=4)
  for rect in _t_polygons(np.asarray(geometry.GOAL_POSE)):
    poly(rect, GOAL_RGB)
  for rect in _t_polygons(state_5[2:5]):
    poly(rect, BLOCK_RGB)
    poly(rect, BLOCK_EDGE_RGB, fill=False)
  center = tuple(np.round(state_5[:2] * scale).astype(int))
  cv2.circle(img, center, 15 * scale, AGENT_RGB, -1, lineType=cv2.LINE_AA, shift=shift)
  cv2.circle(img, center, 11 * scale, AGENT_INNER_RGB, -1, lineType=cv2.LINE_AA, shift=shift)
  img = cv2.resize(img, (size, size))
  if action_2 is not None and np.all(np.isfinite(action_2)):
    coord = tuple((np.asarray(action_2) / WORLD * size).astype(np.int32).tolist())
    cv2.drawMarker(img, coord, (255, 0, 0), cv2.MARKER_CROSS, max(1, int(8 / 96 * size)), max(1, size // 96))
  return img
