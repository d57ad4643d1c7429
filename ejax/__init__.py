"""ejax: Energy Policy in JAX/Flax with batched MuJoCo MJX evaluation."""
