"""Training losses: the energy score (Energy Policy) and MSE (the regression baseline).

Energy score with M >= 2 samples a_1..a_M of the same step and target y, for alpha in (0, 2]:

  L = 2 * mean_i ||a_i - y||^alpha  -  mean_{i<j} ||a_i - a_j||^alpha

With M = 2 this is exactly the paper's ||a1 - y||^a + ||a2 - y||^a - ||a1 - a2||^a. It is averaged over
action steps and the batch. Norms are Euclidean over the action dimension (``over="step"``, the paper: a
proper score of each step's marginal), or over the whole H x A chunk (``over="chunk"``: a proper score of
the chunk's joint distribution, which only a head whose noise is shared by the chunk's steps can match;
``model.noise_per_step=False``).
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def safe_norm_pow(x: jax.Array, alpha: float | jax.Array, axis: int = -1) -> jax.Array:
  """||x||^alpha with a zero (not NaN) gradient where x = 0.

  Autodiff of sqrt at 0 gives inf * 0 = NaN; the double ``where`` keeps both branches finite, as
  mjx's ``math.norm`` does."""
  sq = jnp.sum(jnp.square(x), axis=axis)
  positive = sq > 0.0
  safe_sq = jnp.where(positive, sq, 1.0)
  return jnp.where(positive, safe_sq ** (0.5 * alpha), 0.0)


SCORE_OVER = ("step", "chunk")


def energy_score(samples_MxBxHxA: jax.Array, target_BxHxA: jax.Array, alpha: float = 1.0, over: str = "step"
                 ) -> tuple[jax.Array, dict[str, jax.Array]]:
  """Returns (loss, parts) where parts holds the attraction and repulsion terms (batch means)."""
  chex.assert_rank(samples_MxBxHxA, 4)
  chex.assert_equal_shape([samples_MxBxHxA[0], target_BxHxA])
  num = samples_MxBxHxA.shape[0]
  if num < 2:
    raise ValueError(f"the energy score needs at least 2 samples per step, got {num}")
  if over not in SCORE_OVER:
    raise ValueError(f"unknown energy-score norm {over!r}; valid: {SCORE_OVER}")
  if over == "chunk":  # one vector of H * A numbers per sample: the norm spans the chunk
    samples_MxBxHxA = samples_MxBxHxA.reshape(samples_MxBxHxA.shape[:2] + (1, -1))
    target_BxHxA = target_BxHxA.reshape(target_BxHxA.shape[:1] + (1, -1))
  attract_MxBxH = safe_norm_pow(samples_MxBxHxA - target_BxHxA[None], alpha)
  i, j = jnp.triu_indices(num, k=1)
  repulse_PxBxH = safe_norm_pow(samples_MxBxHxA[i] - samples_MxBxHxA[j], alpha)
  attract = jnp.mean(attract_MxBxH)
  repulse = jnp.mean(repulse_PxBxH)
  return 2.0 * attract - repulse, {"attract": attract, "repulse": repulse}


def mse(pred_BxHxA: jax.Array, target_BxHxA: jax.Array) -> jax.Array:
  chex.assert_equal_shape([pred_BxHxA, target_BxHxA])
  return jnp.mean(jnp.square(pred_BxHxA - target_BxHxA))
