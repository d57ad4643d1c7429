"""Absolute arm actions from robomimic's delta actions, without a replay.

    python -m ejax.data.abs_actions SRC.hdf5 DST.hdf5      # DST = SRC + data/demo_i/actions_abs

robomimic's actions are OSC_POSE deltas: at each step the controller's goal is the current end-effector
pose moved by the scaled action (``envs.robomimic.osc.set_goal``). That goal, written down, is the
absolute action robosuite takes with control_delta=False and Diffusion Policy trains on (its abs_action):
10-D [goal pos 3, goal rotation 6-D 6, gripper 1]. It follows from the step's own observations
(``robot0_eef_pos``, ``robot0_eef_quat``) and the delta, so no simulator is needed. In the MJX tasks the
goal is set from exactly the observed pose, so the two action kinds drive the arm alike (the envs'
``*_abs`` variants take the 10-D form; tests/test_robomimic_abs.py replays both). For a real robosuite file it
is the goal up to robosuite's own bookkeeping (its controller reads the pose once per policy step too).

``python -m ejax.data.generate`` writes ``actions_abs`` next to ``actions``; a config trains on it with
``data.action_key=actions_abs`` and evaluates in the ``*_abs`` env (``--exp square`` and ``--exp can``,
whose default it is; ``--exp lift:abs``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from ejax.data import errors

ABS_KEY = "actions_abs"
POSE_KEYS = ("robot0_eef_pos", "robot0_eef_quat")  # world frame; quat xyzw (robosuite's order)


@jax.jit
@jax.vmap
def _delta_to_abs_N(pos_3, quat_xyzw, a_7):
  from envs.robomimic import osc  # at trace time: importing ejax.data does not load the MuJoCo tasks
  mat_3x3 = osc.quat_wxyz_to_mat(jnp.concatenate([quat_xyzw[3:], quat_xyzw[:3]]))
  return osc.delta_to_abs(pos_3, mat_3x3, jnp.clip(a_7, -1.0, 1.0))


def delta_to_abs(eef_pos_Tx3, eef_quat_xyzw_Tx4, actions_Tx7) -> np.ndarray:
  """(T, 7) delta actions at the (T,) observed poses -> (T, 10) absolute actions, float64 (as robomimic
  stores actions). The delta is clipped to [-1, 1] first, as the controller clips it."""
  args = [jnp.asarray(x, jnp.float32) for x in (eef_pos_Tx3, eef_quat_xyzw_Tx4, actions_Tx7)]
  return np.asarray(_delta_to_abs_N(*args), np.float64)


def delta_to_abs_episodes(episodes) -> list[np.ndarray]:
  """[(eef pos (T_i, 3), eef quat (T_i, 4), actions (T_i, 7)), ...] -> [(T_i, 10), ...]: every episode's
  steps converted as one batch (one compile, whatever the lengths), then cut back into episodes."""
  episodes = list(episodes)
  if not episodes:
    return []
  ends = np.cumsum([len(parts[2]) for parts in episodes])
  flat = delta_to_abs(*(np.concatenate(col) for col in zip(*episodes, strict=True)))
  return np.split(flat, ends[:-1])


def _demo_inputs(path: str, name: str, g: h5py.Group) -> list[np.ndarray]:
  """[eef pos (T, 3), eef quat (T, 4), actions (T, 7)] of one demo, checked."""
  keys = [f"obs/{k}" for k in POSE_KEYS] + ["actions"]
  for key in keys:
    if key not in g:
      raise errors.DataError(path, f"needs '{key}' to compute absolute actions", episode=name, key=key)
  arrays = [g[key][()] for key in keys]
  for key, arr, d in zip(keys, arrays, (3, 4, 7), strict=True):
    if arr.shape != (len(arrays[2]), d):
      raise errors.DataError(path, f"expected shape ({len(arrays[2])}, {d}) (7-D OSC_POSE delta actions and "
                             f"the pose before each), got {arr.shape}", episode=name, key=key)
  return arrays


def add_abs_actions(src: str | os.PathLike, dst: str | os.PathLike) -> dict:
  """Copy ``src`` to ``dst`` with data/<demo>/actions_abs added to every demo (replaced if present), and
  env_args untouched. Every demo is checked and computed before anything is written; ``dst`` appears
  atomically. -> summary (demos, steps, dst)."""
  src, dst = str(src), os.path.abspath(str(dst))
  if os.path.abspath(src) == dst:
    raise ValueError(f"{src}: write the result to another file (the source is left as it is)")
  try:
    f = h5py.File(src, "r")
  except OSError as e:
    raise errors.DataError(src, f"cannot open as HDF5 ({e})") from e
  with f:
    if "data" not in f:
      raise errors.DataError(src, "no 'data' group (not a Robomimic HDF5 file)")
    inputs = {name: _demo_inputs(src, name, f["data"][name]) for name in f["data"]
              if isinstance(f["data"][name], h5py.Group)}
  if not inputs:
    raise errors.DataError(src, "no demos under 'data'")
  abs_by_demo = dict(zip(inputs, delta_to_abs_episodes(inputs.values()), strict=True))
  fd, tmp = tempfile.mkstemp(prefix=os.path.basename(dst) + ".", suffix=".tmp", dir=os.path.dirname(dst))
  os.close(fd)
  try:
    shutil.copyfile(src, tmp)
    with h5py.File(tmp, "r+") as out:
      for name, act in abs_by_demo.items():
        g = out["data"][name]
        if ABS_KEY in g:
          del g[ABS_KEY]
        g.create_dataset(ABS_KEY, data=act)
    os.replace(tmp, dst)
  except BaseException:
    if os.path.exists(tmp):
      os.remove(tmp)
    raise
  return {"demos": len(abs_by_demo), "steps": int(sum(len(a) for a in abs_by_demo.values())), "dst": dst}


def main(argv: Sequence[str] | None = None) -> int:
  p = argparse.ArgumentParser(prog="python -m ejax.data.abs_actions", description=__doc__.splitlines()[0])
  p.add_argument("src", help="Robomimic HDF5 with 7-D delta actions and robot0_eef_pos / robot0_eef_quat")
  p.add_argument("dst", help="copy to write, with data/<demo>/actions_abs")
  args = p.parse_args(argv)
  try:
    s = add_abs_actions(args.src, args.dst)
  except (errors.DataError, ValueError, OSError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  print(f"wrote {s['demos']} demos ({s['steps']} steps) with {ABS_KEY} -> {s['dst']}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
