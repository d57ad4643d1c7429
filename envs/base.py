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


def compiler_options() -> dict:
  """XLA options to jit an MJX env's graphs with (``jax.jit(..., compiler_options=env.compiler_options)``).

  On CPU, XLA's fusion emitters compile MJX's level-by-level kinematics of the 12-body arm chain into code
  ~10x slower than the legacy emitters (kinematics of a 7-hinge chain: 6.0 ms vs 0.5 ms; a 64-env Lift
  step: ~25 s vs 0.14 s on this repo's 2-core CPU machine), and compile PushT's rollouts slower (a
  1,000-episode evaluation with the policy: 57 s vs 47 s to compile, 92 s vs 95 s to run, the same scores),
  so they are switched off there. Elsewhere none."""
  return {"xla_cpu_use_fusion_emitters": False} if jax.default_backend() == "cpu" else {}


# XLA's own optimisation defaults, said explicitly for one jit: a graph that must run optimised even in a
# process whose XLA_FLAGS ask for fast, unoptimised compiles (the test suite's, tests/conftest.py), e.g. the
# host-side frame drawings (envs/pusht/render.py) and the few tests whose graphs run long.
OPTIMISED = {"xla_backend_optimization_level": 3, "xla_llvm_disable_expensive_passes": False}


def freeze_where(done, old: State, new: State) -> State:
  """`old` where `done` (a scalar per env), else `new`: masks the whole pytree so done envs stay put."""
  return jax.tree_util.tree_map(lambda o, n: jnp.where(done, o, n), old, new)
