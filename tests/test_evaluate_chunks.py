"""``evaluate.in_chunks``: a rollout over at most ``chunk`` episodes at a time, in one graph, with the
episodes, keys and trace it is documented to give (the arm tasks' CPU evaluations run this way)."""

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np

from ejax import evaluate
from ejax.data import generate


def toy_rollout(params, init_NxD, key, record=2):
  """Per-episode results that show which initial state and which key each episode got; a trace of the
  first ``record`` episodes shaped like make_rollout's (initial_state (R, D), others (T, R))."""
  n = init_NxD.shape[0]
  results = {"first": init_NxD[:, 0] * params, "noise": jax.random.uniform(key, (n,)),
             "length": jnp.full((n,), n)}
  return results, {"initial_state": init_NxD[:record], "reward": jnp.stack([init_NxD[:record, 1]] * 3)}


def test_chunks_cover_every_episode_once_with_a_key_per_chunk():
  init_7x2 = jnp.arange(14.0).reshape(7, 2)
  key = jax.random.key(3)
  fn = jax.jit(chex.assert_max_traces(evaluate.in_chunks(toy_rollout, 3), n=1))
  results, trace = fn(2.0, init_7x2, key)
  np.testing.assert_array_equal(results["first"], 2.0 * np.arange(0.0, 14.0, 2.0))  # padding dropped
  expected = np.concatenate([jax.random.uniform(jax.random.fold_in(key, c), (3,)) for c in range(3)])[:7]
  np.testing.assert_array_equal(results["noise"], expected)
  np.testing.assert_array_equal(results["length"], np.full(7, 3))  # each chunk is 3 episodes wide
  np.testing.assert_array_equal(trace["initial_state"], init_7x2[:2])  # the first chunk's recorded ones
  assert trace["reward"].shape == (3, 2)
  fn(2.0, init_7x2 + 1.0, key)  # same shapes: no retrace


def test_a_trace_longer_than_a_chunk_joins_the_chunks_in_episode_order():
  init_7x2 = jnp.arange(14.0).reshape(7, 2)
  for record in (5, 9):  # --diagnose records every episode
    rollout = functools.partial(toy_rollout, record=record)
    _, trace = jax.jit(evaluate.in_chunks(rollout, 3, record))(1.0, init_7x2, jax.random.key(0))
    want = init_7x2[:record]  # at most the 7 episodes: the padding's copies are dropped
    np.testing.assert_array_equal(trace["initial_state"], want)
    np.testing.assert_array_equal(trace["reward"], np.stack([want[:, 1]] * 3))


def test_one_chunk_or_none_is_the_rollout_itself():
  init_5x2 = jnp.arange(10.0).reshape(5, 2)
  key = jax.random.key(0)
  plain = toy_rollout(1.0, init_5x2, key)
  for chunk in (None, 0, 5, 8):
    chex.assert_trees_all_equal(evaluate.in_chunks(toy_rollout, chunk)(1.0, init_5x2, key), plain)


def test_arm_tasks_chunk_their_cpu_evaluations():
  from envs import registry
  from envs.robomimic import task
  env = registry.make("lift", max_steps=8)
  assert jax.default_backend() != "cpu" or env.episode_chunk == task.EPISODE_CHUNK_CPU
  assert getattr(registry.make("pusht", max_steps=8), "episode_chunk", None) is None


def test_generator_batches_fit_the_env_s_chunk():
  assert generate.batch_size(258, None) == 258 and generate.batch_size(258, 300) == 258
  assert generate.batch_size(258, 250) == 129  # two equal batches, not 250 + a padded 8
  assert generate.batch_size(1000, 250) == 250 and generate.batch_size(1300, 250) == 217  # 6 x 217 >= 1300
