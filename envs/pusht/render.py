"""Top-down PushT frames on the host (NumPy + OpenCV), in the reference's colours and layout.

``frame(state_5)`` draws the goal T, the block T and the agent for one state
(agent_x, agent_y, block_x, block_y, block_angle) in the 512 x 512 px world, scaled to ``size``.
"""

from __future__ import annotations

import cv2
import numpy as np

from envs.pusht import geometry

WORLD = 512.0
BACKGROUND = (255, 255, 255)
GOAL_COLOUR = (144, 238, 144)   # LightGreen, as gym-pusht
BLOCK_COLOUR = (119, 136, 153)  # LightSlateGray
AGENT_COLOUR = (65, 105, 225)   # RoyalBlue
AGENT_RADIUS = 15.0


def _rect_polygons(pose_3: np.ndarray) -> np.ndarray:
  """(2, 4, 2) world corners of the T's bar and stem."""
  c, s = np.cos(pose_3[2]), np.sin(pose_3[2])
  rot = np.array([[c, -s], [s, c]])
  return geometry.T_RECTS_2x4x2 @ rot.T + pose_3[:2]


def frame(state_5, size: int = 256) -> np.ndarray:
  """(size, size, 3) uint8 RGB."""
  state_5 = np.asarray(state_5, np.float64)
  scale = size / WORLD
  img = np.full((size, size, 3), BACKGROUND, np.uint8)
  for pose, colour in ((np.asarray(geometry.GOAL_POSE), GOAL_COLOUR), (state_5[2:5], BLOCK_COLOUR)):
    for poly in _rect_polygons(pose):
      cv2.fillPoly(img, [np.round(poly * scale * 16).astype(np.int32)], colour, cv2.LINE_AA, shift=4)
  centre = np.round(state_5[:2] * scale * 16).astype(np.int32)
  cv2.circle(img, tuple(int(v) for v in centre), int(round(AGENT_RADIUS * scale * 16)), AGENT_COLOUR, -1,
             cv2.LINE_AA, shift=4)
  return img
