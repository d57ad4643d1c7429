"""Devices: one mesh over every device (all processes), batches on its ``data`` axis, the rest replicated.

Training and evaluation are single-program: the same jitted function runs on 1 CPU, 8 fake CPU
devices (``XLA_FLAGS=--xla_force_host_platform_device_count=8``) and N GPUs on M hosts. Inputs are
global ``jax.Array`` s with a ``NamedSharding``; XLA partitions the step from them and inserts the
gradient all-reduce itself, so there is no ``pmap`` and no per-device code.

Multi-host: ``initialize_distributed()`` calls ``jax.distributed.initialize()`` when the usual
variables (``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``) are set. Every process
builds the same host arrays (the windowed datasets are small and deterministic, so each process holds
all of them, replicated) and ``put`` turns them into global arrays, each process supplying only the
slices its own devices hold.
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ejax import config

DATA = "data"
PARAM_SHARDING = ("replicated", "fsdp")


def initialize_distributed() -> bool:
  """Join a multi-process run if the environment describes one; True if this process is part of one."""
  if jax.distributed.is_initialized():
    return True
  env = {k: os.environ.get(k) for k in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")}
  if not env["JAX_COORDINATOR_ADDRESS"]:
    return False
  missing = [k for k, v in env.items() if not v]
  if missing:
    raise config.ConfigError(f"JAX_COORDINATOR_ADDRESS is set but {', '.join(missing)} are not")
  jax.distributed.initialize(coordinator_address=env["JAX_COORDINATOR_ADDRESS"],
                             num_processes=int(env["JAX_NUM_PROCESSES"]),
                             process_id=int(env["JAX_PROCESS_ID"]))
  return True


def make_mesh(num_devices: int = 0) -> Mesh:
  """A 1-D ``data`` mesh over the first ``num_devices`` of ``jax.devices()`` (0: all of them)."""
  devices = jax.devices()
  if num_devices < 0 or num_devices > len(devices):
    raise config.ConfigError(f"asked for {num_devices} devices; {len(devices)} are visible")
  if num_devices and num_devices < len(devices) and jax.process_count() > 1:
    raise config.ConfigError("a subset of devices is only supported in a single-process run")
  return Mesh(np.asarray(devices[:num_devices or len(devices)]), (DATA,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
  """Leading (batch / episode) axis split over ``data``."""
  return NamedSharding(mesh, P(DATA))


def replicated(mesh: Mesh) -> NamedSharding:
  return NamedSharding(mesh, P())


def check_divisible(n: int, mesh: Mesh, what: str) -> None:
  if n % mesh.size:
    raise config.ConfigError(f"{what}={n} must be divisible by the device count {mesh.size}")


def param_sharding(x, mesh: Mesh, mode: str, min_size: int) -> NamedSharding:
  """Replicated, or (``fsdp``) split on the first axis the device count divides, for arrays of at least
  ``min_size`` elements: small arrays are not worth a gather."""
  if mode not in PARAM_SHARDING:
    raise config.ConfigError(f"train.param_sharding={mode!r}; valid: {', '.join(PARAM_SHARDING)}")
  shape = np.shape(x)
  if mode == "fsdp" and mesh.size > 1 and int(np.prod(shape, dtype=np.int64)) >= min_size:
    for axis, dim in enumerate(shape):
      if dim % mesh.size == 0:
        return NamedSharding(mesh, P(*([None] * axis), DATA))
  return replicated(mesh)


def state_shardings(state: Any, mesh: Mesh, mode: str = "replicated", min_size: int = 0) -> Any:
  """A sharding per leaf of a train state (params, EMA and optimizer moments alike)."""
  return jax.tree.map(lambda x: param_sharding(x, mesh, mode, min_size), state)


def put(tree: Any, shardings: Any) -> Any:
  """Host (or single-device) values -> global arrays with the given shardings (one, or one per leaf).

  Works across processes: each process copies in only the slices of its addressable devices, so every
  process must pass the same values (true for deterministic init and data)."""
  if isinstance(shardings, jax.sharding.Sharding):
    shardings = jax.tree.map(lambda _: shardings, tree)

  def one(x, sharding):
    if isinstance(x, jax.Array) and x.sharding == sharding:
      return x
    if isinstance(x, jax.Array) and not x.is_fully_addressable:  # already global: let XLA move it
      return jax.device_put(x, sharding)
    if jax.dtypes.issubdtype(getattr(x, "dtype", None), jax.dtypes.prng_key):
      impl = jax.random.key_impl(x)
      return jax.random.wrap_key_data(one(jax.random.key_data(x), sharding), impl=impl)
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])

  return jax.tree.map(one, tree, shardings)


def shard_state(state: Any, mesh: Mesh, mode: str = "replicated", min_size: int = 0) -> Any:
  return put(state, state_shardings(state, mesh, mode, min_size))


def pad_to_multiple(x_NxD: np.ndarray, mesh: Mesh) -> tuple[np.ndarray, int]:
  """Repeat the last row so the leading axis splits evenly over the devices; -> (padded, real count).
  Padding rows are valid inputs (copies), and the caller drops their outputs."""
  n = len(x_NxD)
  pad = -n % mesh.size
  if pad:
    x_NxD = np.concatenate([x_NxD, np.repeat(x_NxD[-1:], pad, axis=0)])
  return x_NxD, n


def is_main_process() -> bool:
  """Only process 0 writes logs and reports (checkpoint saves are collective: every process calls them)."""
  return jax.process_index() == 0
