"""Where a policy fails: a per-episode table, a map of the starts coloured by score, videos of the worst.

    python -m ejax.evaluate --ckpt RUN --episodes 1000 --diagnose DIR [--videos 8]

writes, for the first checkpoint at the first noise scale of the evaluation (its first (K, Ta) graph):

    DIR/episodes.csv       one row per episode: index, seed, the env's initial state, max reward, success,
                           final coverage, length, and what the env reads from its trace (PushT: how far
                           the block moved and turned, how far the agent travelled)
    DIR/diagnosis.json     episodes per score band (never scored / partial / close / success), each band's
                           median trace features, and the NUM_LISTED (20) or N worst episodes
    DIR/starts.png         the max-reward histogram; where the env says where its object starts (PushT: the
                           block; the arm tasks: the object, seen from above), a map of the starts coloured
                           by max reward, the goal marked; and the mean max reward per 30-degree bin of the
                           object's start angle (PushT: the block's; the arm tasks: the object's yaw)
    DIR/worst/rank00_episode0123.mp4 ...   the N lowest-scoring episodes, rendered from the same
                           evaluation's trace (nothing is re-run, so a video is the episode that scored)

An env opts into the map with ``start_positions(init_states_NxS) -> (N, 2)``, optionally ``workspace``
((lo, hi) of both axes, drawn to scale; else the starts' own extent), ``goal_position`` (x, y),
``map_units`` (the axes' label) and ``map_y_down`` (image rows, as PushT renders); into the angle panel
with ``start_angles(init_states_NxS) -> (N,)`` radians; ``initial_state_names`` names the table's columns;
``trace_features(initial_NxS, states_TxNxS, length_N) -> {name: (N,)}`` adds columns read from the trace.
"""

from __future__ import annotations

import csv
import json
import pathlib
import sys
from collections.abc import Callable, Mapping

import numpy as np

from ejax import record

# max-reward bands: [lo, hi) except success (max reward 1, i.e. the env's success test held)
BANDS = (("never_scored", 0.0, 0.1), ("partial", 0.1, 0.9), ("close", 0.9, 1.0))
RESULT_COLUMNS = ("max_reward", "success", "final_coverage", "length")
NUM_LISTED = 20  # diagnosis.json lists at least this many of the worst episodes, with or without videos


def worst(max_reward_N: np.ndarray, n: int) -> np.ndarray:
  """Indices of the n lowest max rewards, lowest first (ties in episode order)."""
  return np.argsort(np.asarray(max_reward_N), kind="stable")[:n]


def band_masks(results: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
  mr = np.asarray(results["max_reward"], np.float64)
  ok = np.asarray(results["success"]) > 0
  masks = {name: (mr >= lo) & (mr < hi) & ~ok for name, lo, hi in BANDS}
  masks["success"] = ok
  return masks


def bands(results: Mapping[str, np.ndarray]) -> dict[str, int]:
  """Episodes per band of max reward; ``success`` counts the env's own success flag."""
  return {name: int(m.sum()) for name, m in band_masks(results).items()}


def band_medians(results: Mapping[str, np.ndarray], features: Mapping[str, np.ndarray]) -> dict:
  return {band: {k: float(np.median(v[m])) for k, v in features.items()}
          for band, m in band_masks(results).items() if m.any() and features}


def state_names(env, width: int) -> list[str]:
  names = list(getattr(env, "initial_state_names", ()))
  return names if len(names) == width else [f"init_{i}" for i in range(width)]


def trace_features(env, trace: Mapping | None) -> dict[str, np.ndarray]:
  """The env's per-episode summary of a recorded trace (``env.trace_features(initial, states, length)``;
  PushT: how far the block moved and turned, the agent's travel), or nothing."""
  if not trace or not hasattr(env, "trace_features"):
    return {}
  length_N = record.episode_lengths(trace["done"])
  return {k: np.asarray(v) for k, v in
          env.trace_features(trace["initial_state"], trace["state"], length_N).items()}


def write_table(path: pathlib.Path, env, seeds_N: np.ndarray, init_NxS: np.ndarray,
                results: Mapping[str, np.ndarray]) -> pathlib.Path:
  """``results`` columns: RESULT_COLUMNS first, then any others (trace features) in their order."""
  columns = [c for c in RESULT_COLUMNS if c in results] + [c for c in results if c not in RESULT_COLUMNS]
  with open(path, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["episode", "seed", *state_names(env, init_NxS.shape[1]), *columns])
    for i in range(len(seeds_N)):
      w.writerow([i, int(seeds_N[i]), *(f"{v:.6g}" for v in init_NxS[i]),
                  *(f"{float(results[c][i]):.6g}" for c in columns)])
  return path


def by_angle(angles_N, score_N, bins: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """(bin edges in degrees (bins + 1,), mean score per bin (NaN where empty), episodes per bin) of angles
  taken modulo 360 degrees, bins of 360 / ``bins`` from 0."""
  deg_N = np.mod(np.degrees(np.asarray(angles_N, np.float64)), 360.0)
  edges = np.linspace(0.0, 360.0, bins + 1)
  idx = np.minimum((deg_N / (360.0 / bins)).astype(int), bins - 1)
  count = np.bincount(idx, minlength=bins)
  total = np.bincount(idx, weights=np.asarray(score_N, np.float64), minlength=bins)
  return edges, np.where(count > 0, total / np.maximum(count, 1), np.nan), count


def plot_starts(path: pathlib.Path, env, init_NxS: np.ndarray, results: Mapping[str, np.ndarray],
                caption: str) -> pathlib.Path:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  mr = np.asarray(results["max_reward"], np.float64)
  has_map, has_angle = hasattr(env, "start_positions"), hasattr(env, "start_angles")
  panels = 1 + has_map + has_angle
  fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.6), squeeze=False)
  ax = axes[0, 0]
  ax.hist(mr, bins=np.linspace(0, 1, 21), color="#8fb3d9", edgecolor="#2c5d8f")
  ax.set_xlabel("max reward of the episode")
  ax.set_ylabel("episodes")
  ax.set_title(f"{len(mr)} episodes, mean {mr.mean():.3f}", fontsize=9)
  if has_map:
    ax = axes[0, 1]
    xy_Nx2 = np.asarray(env.start_positions(init_NxS))
    sc = ax.scatter(xy_Nx2[:, 0], xy_Nx2[:, 1], c=mr, cmap="RdYlGn", vmin=0, vmax=1, s=10)
    goal = getattr(env, "goal_position", None)
    if goal is not None:
      ax.plot(*goal, marker="x", color="k", ms=10, mew=2, label="goal")
      ax.legend(loc="upper right", fontsize=8)
    workspace = getattr(env, "workspace", None)
    if workspace is not None:
      lo, hi = workspace
      ax.set_xlim(lo, hi)
      ax.set_ylim(lo, hi)
      ax.set_aspect("equal")
    units = getattr(env, "map_units", None)
    if units:
      ax.set_xlabel(f"x ({units})")
      ax.set_ylabel(f"y ({units})")
    if getattr(env, "map_y_down", False):
      ax.invert_yaxis()
    ax.set_title("where the object starts, coloured by max reward", fontsize=9)
    fig.colorbar(sc, ax=ax, fraction=0.046)
  if has_angle:
    ax = axes[0, panels - 1]
    edges, mean, count = by_angle(env.start_angles(init_NxS), mr)
    ax.bar(edges[:-1], np.nan_to_num(mean), width=np.diff(edges), align="edge", color="#8fb3d9",
           edgecolor="#2c5d8f")
    for mid, m, c in zip((edges[:-1] + edges[1:]) / 2, mean, count):
      if c:
        ax.text(mid, min(m, 0.93) + 0.02, str(c), ha="center", fontsize=7)
    ax.set_xticks(edges[::3])
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("object's start angle (degrees; episodes per bin above the bars)")
    ax.set_ylabel("mean max reward")
    ax.set_title("score by start angle", fontsize=9)
  fig.suptitle(caption, fontsize=8)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path


def write(out_dir: str | pathlib.Path, env, seeds_N: np.ndarray, init_NxS: np.ndarray,
          results: Mapping[str, np.ndarray], trace: Mapping | None, num_videos: int, caption: str = "",
          render: Callable | None = None) -> dict:
  """The files above; returns diagnosis.json's content. ``trace`` holds every episode (``record`` = N) when
  videos are wanted; ``render(state) -> frame`` defaults to the env's ``render_state`` at 256 px."""
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  results = {k: np.asarray(v) for k, v in results.items()}
  init_NxS = np.asarray(init_NxS, np.float64).reshape(len(seeds_N), -1)
  features = trace_features(env, trace)
  write_table(out / "episodes.csv", env, seeds_N, init_NxS, {**results, **features})
  plot_starts(out / "starts.png", env, init_NxS, results, caption)
  pick = worst(results["max_reward"], max(num_videos, NUM_LISTED))
  summary = {"episodes": int(len(seeds_N)), "bands": bands(results),
             "band_edges": {name: [lo, hi] for name, lo, hi in BANDS},
             "worst": [{"episode": int(i), "seed": int(seeds_N[i]),
                        "max_reward": float(results["max_reward"][i]),
                        **{k: float(v[i]) for k, v in features.items()}} for i in pick],
             # per band, the median of each trace feature (PushT: did the never-scored push the block?)
             "band_medians": band_medians(results, features),
             "videos": []}
  if render is None and getattr(env, "renders", True) and hasattr(env, "render_state"):
    render = lambda s: env.render_state(s, 256)  # noqa: E731
  if num_videos and trace and render is not None:
    (out / "worst").mkdir(exist_ok=True)
    fps = round(float(getattr(env, "control_hz", 10.0)))
    for rank, i in enumerate(pick[:num_videos]):
      path = out / "worst" / f"rank{rank:02d}_episode{int(i):04d}.mp4"
      try:
        record.write_mp4(record.episode_frames(trace, int(i), render), path, fps)
      except Exception as e:  # noqa: BLE001 (a renderer's failure must not cost the table and plot)
        print(f"warning: no videos ({type(e).__name__}: {e})", file=sys.stderr)
        break
      summary["videos"].append(str(path.relative_to(out)))
  (out / "diagnosis.json").write_text(json.dumps(summary, indent=2))
  return summary
