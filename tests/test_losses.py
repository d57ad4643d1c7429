"""Energy score and MSE against values computed by hand."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax import losses


def test_energy_score_alpha_one_by_hand():
  # one batch element, one step, 2-D actions: a1 = (3, 4), a2 = (0, 0), y = (0, 4)
  samples = jnp.array([[[[3.0, 4.0]]], [[[0.0, 0.0]]]])
  target = jnp.array([[[0.0, 4.0]]])
  loss, parts = losses.energy_score(samples, target, alpha=1.0)
  # ||a1 - y|| = 3, ||a2 - y|| = 4, ||a1 - a2|| = 5  ->  3 + 4 - 5 = 2
  np.testing.assert_allclose(loss, 2.0, rtol=1e-6)
  np.testing.assert_allclose(parts["attract"], 3.5, rtol=1e-6)
  np.testing.assert_allclose(parts["repulse"], 5.0, rtol=1e-6)


def test_energy_score_alpha_half_by_hand_and_averaged():
  # two steps: step 0 as above, step 1 with a1 = y = (1, 1), a2 = (1, 5)
  samples = jnp.array([[[[3.0, 4.0], [1.0, 1.0]]], [[[0.0, 0.0], [1.0, 5.0]]]])
  target = jnp.array([[[0.0, 4.0], [1.0, 1.0]]])
  loss, _ = losses.energy_score(samples, target, alpha=0.5)
  step0 = 3 ** 0.5 + 4 ** 0.5 - 5 ** 0.5
  step1 = 0.0 + 4 ** 0.5 - 4 ** 0.5
  np.testing.assert_allclose(loss, (step0 + step1) / 2, rtol=1e-6)


def test_energy_score_many_samples_uses_all_pairs():
  samples = jnp.array([0.0, 1.0, 3.0]).reshape(3, 1, 1, 1)
  target = jnp.zeros((1, 1, 1))
  loss, _ = losses.energy_score(samples, target, alpha=1.0)
  # 2 * mean(0, 1, 3) - mean(|0-1|, |0-3|, |1-3|) = 8/3 - 2
  np.testing.assert_allclose(loss, 8 / 3 - 2, rtol=1e-6)


@pytest.mark.parametrize("alpha", [0.5, 1.0, 1.5, 2.0])
def test_gradient_finite_when_samples_coincide(alpha):
  target = jnp.ones((2, 3, 2))
  def f(x):
    samples = jnp.stack([x, x])  # identical samples, and equal to the target
    return losses.energy_score(samples, target, alpha)[0]
  g = jax.grad(f)(target)
  assert np.all(np.isfinite(g))
  np.testing.assert_array_equal(g, 0.0)


def test_energy_score_over_chunk_by_hand():
  # the two steps above, the norm now over the 4 numbers of the chunk:
  # a1 - y = (3, 0, 0, 0), a2 - y = (0, -4, 0, 4), a1 - a2 = (3, 4, 0, -4)
  samples = jnp.array([[[[3.0, 4.0], [1.0, 1.0]]], [[[0.0, 0.0], [1.0, 5.0]]]])
  target = jnp.array([[[0.0, 4.0], [1.0, 1.0]]])
  loss, parts = losses.energy_score(samples, target, alpha=1.0, over="chunk")
  np.testing.assert_allclose(loss, 3.0 + 32 ** 0.5 - 41 ** 0.5, rtol=1e-6)
  np.testing.assert_allclose(parts["repulse"], 41 ** 0.5, rtol=1e-6)
  # a chunk of one step is the per-step score
  first_s, first_t = samples[:, :, :1], target[:, :1]
  one = losses.energy_score(first_s, first_t, alpha=1.0, over="chunk")[0]
  np.testing.assert_allclose(one, losses.energy_score(first_s, first_t, alpha=1.0)[0], rtol=1e-6)
  with pytest.raises(ValueError, match="valid: \\('step', 'chunk'\\)"):
    losses.energy_score(samples, target, over="token")


def test_needs_two_samples():
  with pytest.raises(ValueError, match="at least 2"):
    losses.energy_score(jnp.zeros((1, 1, 1, 2)), jnp.zeros((1, 1, 2)))


def test_mse_by_hand():
  np.testing.assert_allclose(losses.mse(jnp.array([[[1.0, 2.0]]]), jnp.array([[[0.0, 0.0]]])), 2.5)
