"""Which PushT starts a policy fails from: an evaluation's per-episode table (``ejax.evaluate --diagnose``'s
episodes.csv) against where the block starts.

Two questions, each a table of episodes, score and the never-scored fraction (max reward < 0.1) per bin:
- the block's distance to the nearest side of the 512 px scene (a start near the edge needs the agent to get
  round the block to push it inwards);
- the block's distance to the nearest start of a demonstration trained on (the pusht experiment's split:
  Diffusion Policy's 90 training episodes, and their mirror images where the run trained with
  ``data.augment=pusht_mirror``, the default since 2026-12-16), in quartiles: is a failure a start the data
  does not cover?

    python benchmarks/failure_starts.py --episodes DIR/episodes.csv [--augment ""] [--zarr PATH] [--out JSON]

``--augment`` is the evaluated run's ``data.augment`` (default: the pusht experiment's); a run trained on DP's
90 alone (before 2026-12-16, or ``--set data.augment=``) is analysed with ``--augment ""``.
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import sys

import numpy as np

from ejax import config, report
from ejax.data import augment as augment_lib
from ejax.data import split as split_lib
from envs.pusht import mirror

SCENE = 512.0
NEVER_SCORED = 0.1  # ejax.diagnose's band edge
WALL_EDGES = (125.0, 150.0, 175.0, 200.0)


def read_episodes(path: str | pathlib.Path) -> dict[str, np.ndarray]:
  with open(path, newline="") as f:
    rows = list(csv.DictReader(f))
  if not rows:
    raise ValueError(f"{path}: no episodes")
  missing = {"block_x", "block_y", "max_reward"} - set(rows[0])
  if missing:
    raise ValueError(f"{path}: columns {sorted(missing)} missing; expected ejax.diagnose's episodes.csv of "
                     "a PushT evaluation")
  return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def training_starts(zarr_path: str, cfg) -> np.ndarray:
  """(E_train, 2) block xy at the first step of each demonstration the experiment trains on: DP's training
  episodes, followed by their mirror images when ``cfg.data.augment`` names pusht_mirror."""
  import zarr
  root = zarr.open_group(zarr_path, mode="r")
  ends = np.asarray(root["meta/episode_ends"])
  starts = np.concatenate([[0], ends[:-1]])
  masks = split_lib.split(len(ends), cfg.data.val_ratio, cfg.data.max_train_episodes, cfg.data.split_seed)
  xy_Ex2 = np.asarray(root["data/state"])[starts[masks.train], 2:4].astype(np.float64)
  if "pusht_mirror" in augment_lib.names(cfg.data.augment):
    xy_Ex2 = np.concatenate([xy_Ex2, mirror.mirror_xy(xy_Ex2)])
  return xy_Ex2


def rows_by_group(name: str, group_N: np.ndarray, labels, max_reward: np.ndarray) -> list[dict]:
  return [{"by": name, "bin": label, "episodes": int(m.sum()), "score": float(max_reward[m].mean()),
           "never_scored": float((max_reward[m] < NEVER_SCORED).mean())}
          for i, label in enumerate(labels) if (m := group_N == i).any()]


def rows_by_bin(name: str, x: np.ndarray, edges, max_reward: np.ndarray) -> list[dict]:
  labels = ([f"< {edges[0]:g}"] + [f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:])]
            + [f">= {edges[-1]:g}"])
  return rows_by_group(name, np.digitize(x, edges), labels, max_reward)


def analyse(episodes: dict[str, np.ndarray], train_xy_Ex2: np.ndarray) -> list[dict]:
  bx, by, mr = episodes["block_x"], episodes["block_y"], episodes["max_reward"]
  wall = np.minimum.reduce([bx, SCENE - bx, by, SCENE - by])
  near = np.sqrt(((np.stack([bx, by], 1)[:, None] - train_xy_Ex2[None]) ** 2).sum(-1)).min(1)
  quartiles = tuple(float(q) for q in np.round(np.quantile(near, [0.25, 0.5, 0.75]), 1))
  # the two together: is an edge start hard in itself, or because the data has few starts there?
  side, median = WALL_EDGES[1], quartiles[1]
  both = 2 * (wall >= side) + (near >= median)
  both_labels = [f"side {a} {side:g}, training start {b} {median:g}"
                 for a in ("<", ">=") for b in ("<", ">=")]
  return (rows_by_bin("block to the nearest side (px)", wall, WALL_EDGES, mr)
          + rows_by_bin("block to the nearest training start (px, quartiles)", near, quartiles, mr)
          + rows_by_group("both (px; the training start split at its median)", both, both_labels, mr))


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--episodes", required=True, help="ejax.evaluate --diagnose's episodes.csv")
  p.add_argument("--zarr", default=None, help="PushT replay buffer (default: the pusht experiment's)")
  p.add_argument("--augment", default=None,
                 help="the evaluated run's data.augment (default: the pusht experiment's); \"\" for none")
  p.add_argument("--out", default=None, help="write the rows as JSON here")
  started = report.git_commit()  # the commit this run started from
  args = p.parse_args(argv)
  cfg = config.load("pusht")
  if args.augment is not None:
    cfg.data.augment = args.augment
  try:
    episodes = read_episodes(args.episodes)
  except (OSError, ValueError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  rows = analyse(episodes, training_starts(args.zarr or cfg.data.path, cfg))
  print(f"{len(episodes['max_reward'])} episodes, mean score {episodes['max_reward'].mean():.3f}, never "
        f"scored {(episodes['max_reward'] < NEVER_SCORED).mean():.3f}")
  last = None
  for r in rows:
    if r["by"] != last:
      print(f"\n{r['by']:52s} {'episodes':>8s} {'score':>6s} {'never scored':>12s}")
      last = r["by"]
    print(f"  {r['bin']:50s} {r['episodes']:8d} {r['score']:6.3f} {r['never_scored']:12.3f}")
  argv = sys.argv[1:] if argv is None else argv
  report.write_benchmark(args.out, rows, "benchmarks/failure_starts.py", argv, commit=started,
                         episodes_csv=str(args.episodes), augment=cfg.data.augment)
  return 0


if __name__ == "__main__":
  sys.exit(main())
