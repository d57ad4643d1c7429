"""Plain name -> constructor table for the MJX tasks."""

from __future__ import annotations

import functools
from typing import Any, Callable

from envs.pusht import env as pusht_env
from envs.robomimic import can, lift, square

ENVS: dict[str, Callable[..., Any]] = {
  "pusht": pusht_env.PushT,
  "lift": lift.Lift,
  "can": can.Can,
  "square": square.Square,
  "pusht_image": functools.partial(pusht_env.PushT, pixels=True),  # + obs["pixels"], rendered in-graph
  # the arm tasks with absolute 10-D actions [goal pos, goal rotation 6-D, gripper] (envs/robomimic/task.py)
  "lift_abs": functools.partial(lift.Lift, action_mode="abs"),
  "can_abs": functools.partial(can.Can, action_mode="abs"),
  "square_abs": functools.partial(square.Square, action_mode="abs"),
}


def make(name: str, **kwargs) -> Any:
  """make("pusht", max_steps=300) -> env with reset(key), reset_to(state_5), step(state, action)."""
  if name not in ENVS:
    raise KeyError(f"unknown env {name!r}; known: {sorted(ENVS)}")
  return ENVS[name](**kwargs)
