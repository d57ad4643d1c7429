"""Host-side initial states that reproduce the reference's per-seed resets exactly.

Diffusion Policy's PushTEnv.reset draws, for its seed, with the legacy NumPy RandomState:
  agent = (rs.randint(50, 450), rs.randint(50, 450)); block = (rs.randint(100, 400), rs.randint(100, 400));
  angle = rs.randn() * 2 pi - pi
and writes the state in legacy order (position, then angle). Its test episodes use seeds 100000, 100001, ...
(`test_start_seed`), its train episodes seeds 0.. (`train_start_seed`); the 206 human demonstrations start
from the RandomState(episode index) draw. gym-pusht instead draws from `self.np_random` (a PCG64 Generator
seeded through gymnasium) with a uniform angle: `gym_pusht_initial_states` reproduces that.

Pass the (N, 5) result to `jax.vmap(env.reset_to)` (legacy order, the env's default).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

DP_TEST_START_SEED = 100000


def dp_test_seeds(n: int, start: int = DP_TEST_START_SEED) -> np.ndarray:
  """Diffusion Policy's evaluation seeds: start, start + 1, ..."""
  return np.arange(start, start + n, dtype=np.int64)


def initial_states(seeds: Iterable[int]) -> np.ndarray:
  """(N, 5) float64 [agent_x, agent_y, block_x, block_y, block_angle] as DP's reset draws them per seed."""
  rows = []
  for seed in seeds:
    rs = np.random.RandomState(seed=int(seed))
    rows.append(
      [rs.randint(50, 450), rs.randint(50, 450), rs.randint(100, 400), rs.randint(100, 400),
       rs.randn() * 2 * np.pi - np.pi]
    )
  return np.asarray(rows, np.float64).reshape(-1, 5)


def gym_pusht_initial_states(seeds: Iterable[int]) -> np.ndarray:
  """(N, 5) float64 as gym-pusht 0.1.8's `reset(seed=...)` draws them (gymnasium's seeded PCG64)."""
  rows = []
  for seed in seeds:
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed))))
    rows.append(
      [rng.integers(50, 450), rng.integers(50, 450), rng.integers(100, 400), rng.integers(100, 400),
       rng.uniform(-np.pi, np.pi)]
    )
  return np.asarray(rows, np.float64).reshape(-1, 5)
