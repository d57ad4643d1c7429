"""A policy compiled for a control loop: one device call per chunk, the fewest launches we can give it.

    actor = serve.compile_actor(pol, params, jax.random.key(0), obs_example)
    chunk_BxHxA, actor = actor.act(obs_hist_BxTxO)      # env units in, env units out; key carried

What a batch-1 call costs on a GPU is mostly launches, not arithmetic (``benchmarks/latency.py --profile``:
the device is busy ~10 % of a 1.5 ms call). ``compile_actor`` removes the host-side work that does not
have to happen per call:

- parameters are cast once to the compute dtype (bf16 policies otherwise convert every weight every call),
- optionally flattened into one buffer (``flat=True``: one argument to transfer-check instead of ~150),
- the RNG key lives in the actor's state and is split inside the compiled call (no ``split``/indexing
  dispatches between calls),
- the call is lowered and compiled ahead of time for the observation's shape (``jax.jit(...).lower``),
  so a call is one executable launch with no tracing-cache lookup.

The numbers each of these buys are in ``benchmarks/RESULTS.md`` (latency rows by ``variant``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from ejax import policy as policy_lib


def cast_params(params, dtype) -> dict:
  """Floating-point leaves as ``dtype`` (what the modules would cast them to on every call)."""
  dtype = jnp.dtype(dtype)
  return jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, params)


@dataclasses.dataclass(frozen=True)
class Actor:
  """A compiled policy call and its state (parameters as passed to it, the next RNG key)."""
  call: Callable            # (weights, obs, key) -> (chunk, next_key), compiled
  weights: object           # cast params, or their flat buffer
  key: jax.Array

  def act(self, obs_hist_BxTxO) -> tuple[jax.Array, "Actor"]:
    """(B, To, O) env units -> ((B, H, A) env units, the actor with the next key)."""
    chunk_BxHxA, key = self.call(self.weights, obs_hist_BxTxO, self.key)
    return chunk_BxHxA, dataclasses.replace(self, key=key)


def make_call(pol: policy_lib.Policy, unflatten: Callable | None = None) -> Callable:
  """The uncompiled per-chunk function: (weights, obs, key) -> ((B, H, A) env units, next key)."""

  def call(weights, obs_hist_BxTxO, key):
    params = unflatten(weights) if unflatten is not None else weights
    key, sub = jax.random.split(key)
    return pol.sample_chunk(params, obs_hist_BxTxO, sub)[0], key

  return call


def compile_actor(pol: policy_lib.Policy, params, key: jax.Array, obs_example, flat: bool = False
                  ) -> Actor:
  """An ``Actor`` compiled for ``obs_example``'s shape and dtype (a (B, To, O) array, or the image dict).

  ``flat``: pass the parameters as one buffer and slice them inside the call."""
  weights = cast_params(params, pol.net.dtype)
  unflatten = None
  if flat:
    weights, unflatten = ravel_pytree(weights)
  fn = jax.jit(make_call(pol, unflatten))
  compiled = fn.lower(weights, obs_example, key).compile()
  return Actor(compiled, weights, key)
