"""PushT's mirror symmetry: reflecting a whole demonstration across the goal T's axis gives another valid one.

The T is symmetric about its stem (body-frame x -> -x, centre of gravity on the axis), the goal pose
(256, 256, pi/4) puts that axis on the scene's anti-diagonal x + y = 512, and the scene's square is
symmetric about it too. The reflection (x, y) -> (512 - y, 512 - x) therefore maps the goal onto itself,
keeps every coverage (hence reward and success), and maps a physical trajectory to a physical trajectory:
agent positions and targets by the reflection, the block pose (x, y, angle) to (512 - y, 512 - x,
pi/2 - angle). Two things are not exactly symmetric: the walls (7 and 504 px, centred on 255.5, so a
mirrored wall is 1 px off) and nothing else the policy sees (Diffusion Policy's 9 keypoints are not a
symmetric set, but they are recomputed from the mirrored pose, as the env computes them).

``mirror_obs`` maps a demonstration's raw low-dim observation keys and ``mirror_frames`` its camera frames
(the 96 px frame's pixel grid is symmetric too); the data pipeline's ``pusht_mirror`` augmentation
(``ejax.data.augment``) adds a mirrored copy of every training episode, frames included for image policies.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from envs.pusht import geometry

AXIS_SUM = 512.0  # the mirror line x + y = AXIS_SUM passes through the goal
MIRRORED_KEYS = ("state", "keypoint", "agent_pos")


def mirror_xy(xy_Nx2: np.ndarray) -> np.ndarray:
  """(..., 2) points (agent positions, action targets) -> their mirror images."""
  xy = np.asarray(xy_Nx2)
  return np.stack([AXIS_SUM - xy[..., 1], AXIS_SUM - xy[..., 0]], -1).astype(xy.dtype)


def mirror_pose(pose_Nx3: np.ndarray) -> np.ndarray:
  """(..., 3) block poses (x, y, angle) of the body origin -> the mirrored block's pose."""
  pose = np.asarray(pose_Nx3)
  return np.concatenate([mirror_xy(pose[..., :2]), (np.pi / 2 - pose[..., 2:3]).astype(pose.dtype)], -1)


def mirror_state(state_Nx5: np.ndarray) -> np.ndarray:
  """(..., 5) [agent_x, agent_y, block_x, block_y, block_angle] -> the mirrored scene's."""
  s = np.asarray(state_Nx5)
  return np.concatenate([mirror_xy(s[..., :2]), mirror_pose(s[..., 2:5])], -1)


def keypoints_np(pose_Nx3: np.ndarray) -> np.ndarray:
  """(N, 9, 2) Diffusion Policy's keypoints of N poses, as the env computes them (``geometry.keypoints``)."""
  import jax
  import jax.numpy as jnp
  return np.asarray(jax.vmap(geometry.keypoints)(jnp.asarray(pose_Nx3, jnp.float32)))


def mirror_frames(img_NxHxWxC: np.ndarray) -> np.ndarray:
  """(..., H, W, C) frames of the scene (rows = y, columns = x, square) -> the mirrored scene's frames:
  pixel (row, col) moves to (W - 1 - col, H - 1 - row), a transpose of the half-turned image."""
  img = np.asarray(img_NxHxWxC)
  return np.ascontiguousarray(np.swapaxes(img[..., ::-1, ::-1, :], -3, -2))


def mirror_obs(obs: Mapping[str, np.ndarray], action_NxA: np.ndarray) -> tuple[dict, np.ndarray]:
  """A demonstration's raw PushT observations by key and its (N, 2) absolute-target actions, mirrored.

  Keys: ``state`` (N, 5), ``keypoint`` (N, 9, 2) (recomputed from the mirrored state, so ``state`` must be
  among the keys), ``agent_pos`` (N, 2). Any other key raises (frames go through ``mirror_frames``)."""
  unknown = sorted(set(obs) - set(MIRRORED_KEYS))
  if unknown:
    raise ValueError(f"pusht_mirror cannot mirror observation keys {unknown}; it mirrors "
                     f"{list(MIRRORED_KEYS)} (low-dim PushT)")
  if "keypoint" in obs and "state" not in obs:
    raise ValueError("pusht_mirror recomputes 'keypoint' from the block pose in 'state'; add 'state' to "
                     "the observation keys read (e.g. obs_keys ('keypoint', 'state[0:2]'))")
  out = {}
  if "state" in obs:
    out["state"] = mirror_state(obs["state"])
  if "keypoint" in obs:
    kp = keypoints_np(out["state"][:, 2:5])
    out["keypoint"] = kp.reshape(np.shape(obs["keypoint"])).astype(np.asarray(obs["keypoint"]).dtype)
  if "agent_pos" in obs:
    out["agent_pos"] = mirror_xy(obs["agent_pos"])
  action = np.asarray(action_NxA)
  if action.shape[-1] != 2:
    raise ValueError(f"pusht_mirror mirrors (N, 2) target actions, got {action.shape}")
  return out, mirror_xy(action)
