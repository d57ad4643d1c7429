"""Convert a Diffusion Policy zarr replay buffer into a Robomimic HDF5 file.

  python -m ejax.data.convert SRC.zarr DST.hdf5 [--obs-keys keypoint state ...] [--action-key action]
  python -m ejax.data.convert SRC.zarr DST.hdf5 --obs-keys img state     # frames too (uint8, gzip)

Each zarr episode becomes data/demo_<i> with obs/<key> for the chosen keys and actions from the action
key; rewards are zeros and dones mark the last step (the replay buffer records neither). The input is
fully validated before the output is written, and the output appears atomically, so a failed run
leaves no partial file. Exit status 0 on success, 2 on bad input (message on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from ejax.data import episodes as episodes_lib
from ejax.data import errors, robomimic_hdf5, zarr_replay


def convert(src: str | os.PathLike, dst: str | os.PathLike, obs_keys: Sequence[str] = ("keypoint", "state"),
            action_key: str = "action", env_name: str | None = None, progress: bool = False,
            uint8_keys: Sequence[str] = ("img",)) -> dict:
  """Convert and return a summary (episodes, steps, keys, destination). ``uint8_keys`` among the obs keys
  are frames stored as 0..255 floats (DP's ``img``): written as uint8, gzip-compressed (robomimic's own
  image datasets are gzip too)."""
  obs_keys = list(obs_keys)
  if action_key in obs_keys:
    raise ValueError(f"action key '{action_key}' is also listed as an observation key")
  ds = zarr_replay.read(src, obs_keys + [action_key], uint8_keys=[k for k in uint8_keys if k in obs_keys])
  data = {f"obs/{k}": ds.data[k] for k in obs_keys}
  data["actions"] = ds.data[action_key]
  out = episodes_lib.Dataset(data=data, episode_ends=ds.episode_ends, source=ds.source)
  env_args = {
      "env_name": env_name or os.path.splitext(os.path.basename(os.path.normpath(str(src))))[0],
      "type": None,  # no Robomimic env type: these demonstrations come from a non-robosuite task
      "env_kwargs": {},
      "converted_from": os.path.abspath(str(src)),
      "action_key": action_key,
  }
  path = robomimic_hdf5.write(dst, out, env_args=env_args, progress=progress)
  return {"episodes": out.num_episodes, "steps": out.num_steps, "obs_keys": obs_keys, "dst": path}


def main(argv: Sequence[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="python -m ejax.data.convert", description=__doc__.split("\n")[0])
  parser.add_argument("src", help="Diffusion Policy zarr replay buffer (directory)")
  parser.add_argument("dst", help="Robomimic HDF5 file to write")
  parser.add_argument("--obs-keys", nargs="+", default=["keypoint", "state"],
                      help="data/ keys to store as obs")
  parser.add_argument("--action-key", default="action", help="data/ key holding the actions")
  parser.add_argument("--env-name", default=None, help="env_args env_name (default: the source's name)")
  parser.add_argument("--uint8-keys", nargs="*", default=["img"],
                      help="obs keys holding 0..255 frames, written as uint8 (default: img)")
  parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
  args = parser.parse_args(argv)
  try:
    summary = convert(args.src, args.dst, args.obs_keys, args.action_key, args.env_name,
                      progress=not args.no_progress, uint8_keys=args.uint8_keys)
  except (errors.DataError, ValueError, OSError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  print(f"wrote {summary['episodes']} demos, {summary['steps']} steps, obs {summary['obs_keys']} "
        f"-> {summary['dst']}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
