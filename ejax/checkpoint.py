"""Orbax checkpoints: the train state plus a JSON record (config, normalisation stats, data info).

Saves are synchronous and atomic: orbax writes each step to a temporary directory and renames it
only once complete, so a run killed mid-save leaves the previous checkpoint as the latest usable one.
The checkpoint alone is enough to rebuild the policy (``load_policy_record``). Multi-host: every
process calls ``save`` (orbax coordinates them; each writes the shards it owns, process 0 the record).
"""

from __future__ import annotations

import pathlib
from typing import Any

import jax
import orbax.checkpoint as ocp


def manager(workdir: str | pathlib.Path, keep: int = 2) -> ocp.CheckpointManager:
  directory = pathlib.Path(workdir).resolve() / "checkpoints"
  options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
  return ocp.CheckpointManager(directory, options=options)


def save(mgr: ocp.CheckpointManager, step: int, state: Any, record: dict) -> None:
  mgr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                         record=ocp.args.JsonSave(record)), force=True)
  mgr.wait_until_finished()


def _abstract(x):
  if isinstance(x, jax.Array):
    return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding)
  return x


def latest_step(mgr: ocp.CheckpointManager) -> int | None:
  return mgr.latest_step()


def restore(mgr: ocp.CheckpointManager, target_state: Any, step: int | None = None) -> tuple[Any, dict]:
  """Restore onto ``target_state``'s layout (arrays or ``jax.ShapeDtypeStruct`` s with shardings), not the
  saving run's: a checkpoint written on 8 devices restores on 1, or FSDP-sharded onto a replicated mesh."""
  step = mgr.latest_step() if step is None else step
  if step is None:
    raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
  abstract_state = jax.tree.map(_abstract, target_state)
  out = mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract_state),
                                                  record=ocp.args.JsonRestore()))
  return out.state, out.record


def one_device_target(mgr: ocp.CheckpointManager, step: int) -> Any:
  """The saved state's tree as ``jax.ShapeDtypeStruct`` s on this process's first device: a target that
  restores any checkpoint, whatever device count or mesh wrote it, without building the train state."""
  meta = ocp.StandardCheckpointer().metadata(mgr.directory / str(step) / "state")
  tree = getattr(meta, "item_metadata", meta)
  one = jax.sharding.SingleDeviceSharding(jax.devices()[0])
  return jax.tree.map(lambda m: jax.ShapeDtypeStruct(tuple(m.shape), m.dtype, sharding=one), tree)


def restore_record(workdir: str | pathlib.Path, step: int | None = None) -> tuple[int, dict]:
  mgr = manager(workdir)
  step = mgr.latest_step() if step is None else step
  if step is None:
    raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
  out = mgr.restore(step, args=ocp.args.Composite(record=ocp.args.JsonRestore()))
  return step, out.record
