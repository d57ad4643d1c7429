"""Policy.chunk with inference_samples K > 1: K chunks from one transformer pass, the medoid run."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax import config, evaluate, policy


def test_medoid_index_by_hand():
  # two batch elements, three 1-D samples: summed |distances| 11/9/19 -> 1; 11/19/10 -> 2
  x_KxBx1 = jnp.asarray([[[0.0], [5.0]], [[1.0], [-5.0]], [[10.0], [4.0]]])
  np.testing.assert_array_equal(policy.medoid_index(x_KxBx1), [1, 2])
  # Euclidean over the trailing axes, not per coordinate: (3, 4) is 5 from the origin
  x_Kx1x2 = jnp.asarray([[[0.0, 0.0]], [[3.0, 4.0]], [[6.0, 8.0]], [[3.0, 4.1]]])
  np.testing.assert_array_equal(policy.medoid_index(x_Kx1x2), [1])


@pytest.mark.parametrize("exp", ["pusht:smoke", "pusht_mse:smoke"])
def test_chunk_is_the_medoid_of_the_samples_one_pass_draws(exp):
  cfg = config.apply_overrides(config.load(exp), ["model.inference_samples=5"])
  env = evaluate.make_env(cfg)
  pol, params = policy.untrained(cfg, env, jax.random.key(0))
  assert pol.inference_samples == 5
  leaves, tree = jax.tree.flatten(params)  # away from the init's zero adaLN gates, so the noise matters
  keys = jax.random.split(jax.random.key(3), len(leaves))
  params = jax.tree.unflatten(tree, [x + 0.2 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])
  obs_BxTxO = jax.random.uniform(jax.random.key(1), (3, pol.obs_horizon, 20), maxval=512.0)
  key = jax.random.key(9)
  samples_KxBxHxA = pol.sample_chunk(params, obs_BxTxO, key, 5)
  chunk_BxHxA = pol.chunk(params, obs_BxTxO, key)
  assert chunk_BxHxA.shape == (3, pol.horizon, 2)
  scale_A = np.asarray(pol.stats["action"]["scale"])  # normalised units: x * scale + offset
  flat = (np.asarray(samples_KxBxHxA) * scale_A).reshape(5, 3, -1)
  for b in range(3):
    d = np.sqrt(((flat[:, b, None] - flat[None, :, b]) ** 2).sum(-1)).sum(-1)  # by hand, per sample
    np.testing.assert_allclose(chunk_BxHxA[b], samples_KxBxHxA[int(np.argmin(d)), b], atol=1e-4)
  one = dataclasses.replace(pol, inference_samples=1)
  first_BxHxA = pol.sample_chunk(params, obs_BxTxO, key)[0]
  np.testing.assert_array_equal(one.chunk(params, obs_BxTxO, key), first_BxHxA)
