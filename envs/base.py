"""The env contract shared by every MJX task: a frozen pytree State, reset(key) / step(state, action)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx


@struct.dataclass
class State:
  """One environment (or a batch of them, under vmap). All leaves are arrays; nothing is mutated in place.

  data: the MJX physics state. obs: dict of observation arrays. reward: scalar float. done: scalar bool
  (success, time limit or non-finite physics; a done state is frozen by `step`). metrics: dict of scalar
  floats for logging / evaluation. info: dict of bookkeeping arrays (step counter, ...).
  """

  data: mjx.Data
  obs: dict[str, jax.Array]
  reward: jax.Array
  done: jax.Array
  metrics: dict[str, jax.Array]
  info: dict[str, Any]


def freeze_where(done, old: State, new: State) -> State:
  """`old` where `done` (a scalar per env), else `new`: masks the whole pytree so done envs stay put."""
  return jax.tree_util.tree_map(lambda o, n: jnp.where(done, o, n), old, new)
