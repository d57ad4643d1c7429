"""Host-side PushT picture (NumPy in, uint8 NumPy out) for videos and the Gymnasium adapter.

The drawing itself is envs.pusht.raster (JAX, jitted once per size), so training videos, gym render() and
the env's "pixels" observation are the same picture; this module adds only gym-pusht's red action cross,
which the pixel observation does not have. The earlier OpenCV drawing matched the recorded frames to
MAE 0.21 / 255 and the rasteriser to 0.25 (FIDELITY.md, Rendering), so one implementation is enough.
"""

from __future__ import annotations

import functools

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from envs import base
from envs.pusht import raster

WORLD = raster.WORLD
# uint8 colours, for callers that check pixels (RGB).
GOAL_RGB, BLOCK_RGB, BLOCK_EDGE_RGB, AGENT_RGB, AGENT_INNER_RGB, WALL_RGB = (
  tuple(int(c) for c in rgb)
  for rgb in (raster.GOAL_RGB, raster.BLOCK_RGB, raster.BLOCK_EDGE_RGB, raster.AGENT_RGB,
              raster.AGENT_INNER_RGB, raster.WALL_RGB)
)


@functools.lru_cache(maxsize=None)
def _jitted(size: int):
  # compiled optimised (envs.base.OPTIMISED) even under the test suite's fast-compile XLA_FLAGS, where a
  # 256 px video frame took 52 ms instead of 28 ms on a 2-core CPU (a run's videos and a diagnosis's:
  # hundreds of frames)
  return jax.jit(functools.partial(raster.render, size=size), compiler_options=base.OPTIMISED)


def render(state_5, size: int = 96, action_2=None) -> np.ndarray:
  """(size, size, 3) uint8 RGB of [agent_x, agent_y, block_x, block_y, block_angle] (rows = y, as gym-pusht).

  `action_2` (px) adds gym-pusht's red cross marker, as its render() does.
  """
  img = np.array(_jitted(int(size))(jnp.asarray(state_5, jnp.float32)))
  if action_2 is not None and np.all(np.isfinite(action_2)):
    coord = tuple((np.asarray(action_2) / WORLD * size).astype(np.int32).tolist())
    cv2.drawMarker(img, coord, (255, 0, 0), cv2.MARKER_CROSS, max(1, int(8 / 96 * size)), max(1, size // 96))
  return img
