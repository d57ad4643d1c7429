"""The multimodality probe: from one PushT state that can be solved by going round the block on either
side, N sampled rollouts of T steps per model (one graph for every model of every head), each rollout
labelled by the side the agent goes, and the fraction per side; plus the synthetic two-mode check.

A rollout's side is the sign of the agent's largest lateral excursion from its start, perpendicular to
the line from its start to the block's centre of gravity ("right" as drawn: image rows are y, downward);
an excursion under ``threshold`` px is "neither" (the agent went straight or stayed).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ejax import sweep, toy_data
from ejax.data import normalize
from ejax.model import policy_net

SIDES = ("left", "right", "neither")
COLOURS = ("#d62728", "#1f77b4", "#7f7f7f")  # of the sides in plots
# The block upside down from the goal (goal angle + pi) on the goal's position, the agent 60 px beyond
# the end of its stem on the T's axis of symmetry: the T can be turned either way round, so either side
# is a demonstrated-like solution and the scene is mirror-symmetric about the agent-block line.
PROBE_BLOCK = (256.0, 256.0, np.pi / 4 + np.pi)
PROBE_AGENT_LOCAL = (0.0, 180.0)  # body frame: the stem ends at y = 120


def probe_state() -> np.ndarray:
  """(5,) [agent_x, agent_y, block_x, block_y, block_angle] of the probe."""
  x, y, angle = PROBE_BLOCK
  c, s = np.cos(angle), np.sin(angle)
  lx, ly = PROBE_AGENT_LOCAL
  return np.array([x + c * lx - s * ly, y + s * lx + c * ly, x, y, angle], np.float32)


def block_cog(state_5: np.ndarray) -> np.ndarray:
  from envs.pusht import geometry
  return np.asarray(geometry.origin_to_cog(jnp.asarray(state_5[2:5])))[:2]


def sides(agent_NxTx2: np.ndarray, start_2: np.ndarray, target_2: np.ndarray, threshold: float = 20.0
          ) -> np.ndarray:
  """(N,) labels: 0 left, 1 right, 2 neither (``SIDES``), of rollouts starting at ``start_2`` facing
  ``target_2``."""
  toward_2 = np.asarray(target_2, np.float64) - np.asarray(start_2, np.float64)
  toward_2 /= np.linalg.norm(toward_2)
  right_2 = np.array([-toward_2[1], toward_2[0]])  # right-hand side as drawn (rows = y, downward)
  lateral_NxT = (np.asarray(agent_NxTx2, np.float64) - start_2) @ right_2
  extreme_N = lateral_NxT[np.arange(len(lateral_NxT)), np.abs(lateral_NxT).argmax(1)]
  return np.where(np.abs(extreme_N) < threshold, 2, np.where(extreme_N > 0, 1, 0))


def fractions(labels_N: np.ndarray) -> dict[str, float]:
  return {name: float(np.mean(labels_N == i)) for i, name in enumerate(SIDES)}


def rollouts(groups: Sequence[sweep.Trained], init_5: np.ndarray, num: int, steps: int, key: jax.Array):
  """Per group, (K, num, steps, 5) states of ``num`` rollouts of every model from ``init_5``, in one graph
  (each rollout its own policy noise)."""
  _, traces, timing = sweep.evaluate_groups(groups, num, key, init_Ex5=np.tile(init_5, (num, 1)),
                                            max_steps=steps, record=True)
  return traces, timing


def mode_table(groups: Sequence[sweep.Trained], traces, init_5: np.ndarray, threshold: float = 20.0
               ) -> list[dict]:
  """One row per (group, variant): per side the fraction of rollouts (mean over seeds, per seed, 95%
  t-interval across seeds)."""
  start_2, target_2 = np.asarray(init_5[:2]), block_cog(init_5)
  rows = []
  for g, states_KxNxTx5 in zip(groups, traces):
    per_model = [fractions(sides(s[..., :2], start_2, target_2, threshold)) for s in states_KxNxTx5]
    for scal, members in sweep.by_variant(g, per_model).items():
      row = {"group": g.name, **dict(scal), "seeds": [v["seed"] for v, _ in members],
             "rollouts": int(states_KxNxTx5.shape[1])}
      for side in SIDES:
        row.update(sweep.seed_stats(side, [f[side] for _, f in members]))
      rows.append(row)
  return rows


def plot_rollouts(ax, init_5: np.ndarray, states_NxTx5: np.ndarray, title: str = "", threshold: float = 20.0,
                  size: int = 512):
  """The probe scene (the env's renderer) with every rollout's agent path, coloured by side."""
  from envs.pusht import render
  ax.imshow(render.render(init_5, size), extent=(0, render.WORLD, render.WORLD, 0))
  labels = sides(states_NxTx5[..., :2], init_5[:2], block_cog(init_5), threshold)
  for path_Tx2, label in zip(states_NxTx5[..., :2], labels):
    ax.plot(path_Tx2[:, 0], path_Tx2[:, 1], color=COLOURS[label], alpha=0.5, lw=1)
  counts = ", ".join(f"{name} {np.mean(labels == i):.0%}" for i, name in enumerate(SIDES))
  ax.set_title(f"{title}\n{counts}", fontsize=8)
  ax.set_xticks([])
  ax.set_yticks([])
  return ax


def _toy_sampler(tr, cfg, num: int, key: jax.Array):
  """params -> (num, H, 2) normalised chunks of a model trained on the synthetic two-mode data (its
  observations are all zero)."""
  obs_NxTxO = jnp.zeros((num, cfg.data.obs_horizon, tr.info["obs_dim"]))
  return lambda params: policy_net.sample(tr.net, params, obs_NxTxO, key, 1, cfg.model.noise_dist)[0]


def toy_samples(group: sweep.Trained, num: int, key: jax.Array) -> np.ndarray:
  """(K, num, H, 2) chunks, env units, of every model of a group trained on the synthetic two-mode data
  (one ``vmap``)."""
  one = _toy_sampler(group.trainer, group.cfg, num, key)
  samples_KxNxHx2 = np.asarray(jax.jit(jax.vmap(one))(group.params_K))
  return normalize.unnormalize(samples_KxNxHx2, group.trainer.stats["action"])


def toy_chunks(tr, cfg, params, num: int, key: jax.Array) -> np.ndarray:
  """(num, H, 2) chunks, env units, of one model (``train.train``'s trainer and eval params) trained on the
  synthetic two-mode data."""
  chunks_NxHx2 = np.asarray(jax.jit(_toy_sampler(tr, cfg, num, key))(params))
  return normalize.unnormalize(chunks_NxHx2, tr.stats["action"])


def toy_table(group: sweep.Trained, samples_KxNxHx2: np.ndarray, on_mode: float = 0.1) -> list[dict]:
  """Per variant: ``on_mode`` = fraction of sampled steps within ``on_mode`` of a mode; ``mode0`` = fraction
  of steps nearer mode 0 (the data's share is ``cfg.data.mode_prob``); mean over seeds and 95% CIs."""
  per_model = []
  for chunks_NxHx2 in samples_KxNxHx2:
    mode_NxH, dist_NxH = toy_data.classify_steps(chunks_NxHx2)
    per_model.append({"on_mode": np.mean(dist_NxH < on_mode), "mode0": np.mean(mode_NxH == 0)})
  rows = []
  for scal, members in sweep.by_variant(group, per_model).items():
    row = {"group": group.name, **dict(scal), "seeds": [v["seed"] for v, _ in members],
           "data_mode0": group.cfg.data.mode_prob}
    for m in ("on_mode", "mode0"):
      row.update(sweep.seed_stats(m, [x[m] for _, x in members]))
    rows.append(row)
  return rows


def plot_mode_bars(ax, rows: Sequence[dict], title: str = ""):
  """Stacked bars: per head (row) the fraction of rollouts going left / right / neither."""
  x = np.arange(len(rows))
  bottom = np.zeros(len(rows))
  for side, colour in zip(SIDES, COLOURS):
    vals = np.array([r[side] for r in rows])
    ax.bar(x, vals, bottom=bottom, color=colour, label=side)
    bottom += vals
  ax.set_xticks(x, [r["group"] for r in rows])
  ax.set_ylabel("fraction of rollouts (mean over seeds)")
  ax.set_title(title, fontsize=8)
  ax.legend(fontsize=7)
  return ax
