"""Optimiser, learning-rate schedule and the weight EMA (Diffusion Policy's choices, all configurable)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections
import optax


def schedule(optim_cfg: ml_collections.ConfigDict, total_steps: int) -> optax.Schedule:
  """Linear warmup to ``optim_cfg.lr``, then cosine decay to 0 or constant: ``lr`` times a unit-peak shape,
  so ``lr`` may be a traced array (``ejax.sweep`` varies it inside one graph; optax's own warmup-cosine
  branches on its peak value in Python)."""
  warmup = min(optim_cfg.warmup_steps, max(total_steps - 1, 0))
  if optim_cfg.schedule == "cosine":
    shape = optax.warmup_cosine_decay_schedule(0.0, 1.0, warmup, max(total_steps, warmup + 1), 0.0)
  elif optim_cfg.schedule == "constant":
    shape = optax.join_schedules([optax.linear_schedule(0.0, 1.0, warmup), optax.constant_schedule(1.0)],
                                 [warmup])
  else:
    raise ValueError(f"unknown schedule {optim_cfg.schedule!r}; valid: cosine, constant")
  lr = optim_cfg.lr
  return lambda count: lr * shape(count)


def decay_mask(optim_cfg: ml_collections.ConfigDict):
  """Which leaves weight decay touches: ``optim.decay`` = "all" (every parameter) or "kernels" (only the
  dense / attention kernels: Diffusion Policy's transformer exempts biases, LayerNorm, embeddings and
  position embeddings)."""
  how = optim_cfg.get("decay", "all")
  if how == "all":
    return None
  if how == "kernels":
    return lambda params: jax.tree_util.tree_map_with_path(
        lambda path, _: getattr(path[-1], "key", None) == "kernel", params)
  raise ValueError(f"unknown optim.decay {how!r}; valid: all, kernels")


CLIP_NORMS = ("leaves", "flat")


def global_norm(optim_cfg: ml_collections.ConfigDict, tree) -> jax.Array:
  """The Euclidean norm of every leaf together, as ``optim.clip_norm`` computes it: "leaves" (optax's: one
  sum of squares a leaf, then their sum; on a GPU one reduction kernel a leaf, 160 a step for the PushT
  policy) or "flat" (one reduction over the leaves' concatenation). The same number up to float32 rounding."""
  how = optim_cfg.get("clip_norm", "leaves")  # a config without the key predates "flat"
  if how == "leaves":
    return optax.tree.norm(tree)
  if how == "flat":
    leaves = jax.tree.leaves(tree)
    flat = jnp.concatenate([jnp.ravel(x).astype(jnp.float32) for x in leaves]) if leaves else jnp.zeros(0)
    return jnp.sqrt(jnp.sum(jnp.square(flat)))
  raise ValueError(f"unknown optim.clip_norm {how!r}; valid: {CLIP_NORMS}")


def clip_by_global_norm(optim_cfg: ml_collections.ConfigDict) -> optax.GradientTransformation:
  """optax's ``clip_by_global_norm(optim.grad_clip)`` with the norm computed as ``global_norm`` says: the
  same empty state, the same arithmetic around the norm (the unused branch masked before the division)."""
  if optim_cfg.get("clip_norm", "leaves") == "leaves":
    return optax.clip_by_global_norm(optim_cfg.grad_clip)
  max_norm = optim_cfg.grad_clip

  def update_fn(updates, state, params=None):
    del params
    g_norm = global_norm(optim_cfg, updates)
    trigger = g_norm < max_norm
    g_norm = jnp.where(trigger, 1.0, g_norm)
    updates = jax.tree.map(lambda t: jax.lax.select(trigger, t, (t / g_norm.astype(t.dtype)) * max_norm),
                           updates)
    return updates, state

  return optax.GradientTransformation(optax.init_empty_state, update_fn)


def optimizer(optim_cfg: ml_collections.ConfigDict, lr: optax.Schedule) -> optax.GradientTransformation:
  return optax.chain(
      clip_by_global_norm(optim_cfg),
      optax.adamw(lr, b1=optim_cfg.b1, b2=optim_cfg.b2, weight_decay=optim_cfg.weight_decay,
                  mask=decay_mask(optim_cfg)),
  )


def ema_decay(ema_cfg: ml_collections.ConfigDict, step: jax.Array) -> jax.Array:
  """Diffusion Policy's EMAModel warmup: 1 - (1 + n / inv_gamma) ** -power, capped at max_decay.

  ``step`` counts optimizer updates already applied (0 before the first)."""
  n = jnp.maximum(step.astype(jnp.float32) - 1.0, 0.0)
  decay = 1.0 - (1.0 + n / ema_cfg.inv_gamma) ** -ema_cfg.power
  decay = jnp.clip(decay, 0.0, ema_cfg.max_decay)
  return jnp.where(n <= 0.0, 0.0, decay) if ema_cfg.enabled else jnp.zeros_like(decay)


def ema_update(ema_params, params, decay: jax.Array):
  return jax.tree.map(lambda e, p: decay * e + (1.0 - decay) * p, ema_params, params)
