"""Orbax checkpoints: the train state plus a JSON record (config, normalisation stats, data info).

Saves are synchronous and atomic: orbax writes each step to a temporary directory and renames it
only once complete, so a run killed mid-save leaves the previous checkpoint as the latest usable one.
The checkpoint alone is enough to rebuild the policy (``load_policy_record``).
"""

from __future__ import annotations

import pathlib
from typing import Any

import orbax.checkpoint as ocp


def manager(workdir: str | pathlib.Path, keep: int = 2) -> ocp.CheckpointManager:
  directory = pathlib.Path(workdir).resolve() / "checkpoints"
  options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
  return ocp.CheckpointManager(directory, options=options)


def save(mgr: ocp.CheckpointManager, step: int, state: Any, record: dict) -> None:
  mgr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                         record=ocp.args.JsonSave(record)), force=True)
  mgr.wait_until_finished()


def latest_step(mgr: ocp.CheckpointManager) -> int | None:
  return mgr.latest_step()


def restore(mgr: ocp.CheckpointManager, abstract_state: Any, step: int | None = None) -> tuple[Any, dict]:
  step = mgr.latest_step() if step is None else step
  if step is None:
    raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
  out = mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract_state),
                                                  record=ocp.args.JsonRestore()))
  return out.state, out.record


def restore_record(workdir: str | pathlib.Path, step: int | None = None) -> tuple[int, dict]:
  mgr = manager(workdir)
  step = mgr.latest_step() if step is None else step
  if step is None:
    raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
  out = mgr.restore(step, args=ocp.args.Composite(record=ocp.args.JsonRestore()))
  return step, out.record
