"""Rollout recordings: MP4 videos (OpenCV) and MCAP logs (Foxglove opens them).

A trace is what ``evaluate.make_rollout(..., record=K)`` returns: per step (T, K, ...) arrays of the
env's ``state`` observation, the executed action, reward and done flag, plus the initial states.
MCAP messages are JSON on one topic per episode (``/episode_<k>``), with schema-described fields, so
any MCAP reader (or Foxglove's plot panel) can read them without ejax.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Callable

import cv2
import numpy as np
from mcap.writer import Writer

STEP_SCHEMA = {
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        "state": {"type": "array", "items": {"type": "number"}},
        "action": {"type": "array", "items": {"type": "number"}},
        "reward": {"type": "number"},
        "done": {"type": "boolean"},
    },
}


def episode_lengths(done_TxN: np.ndarray) -> np.ndarray:
  """(N,) steps until (and including) each episode's first done; the whole trace if never done."""
  done = np.asarray(done_TxN, bool)
  return np.where(done.any(0), done.argmax(0) + 1, done.shape[0])


def episode_length(done_T: np.ndarray) -> int:
  """Steps until (and including) the first done; the whole trace if never done."""
  return int(episode_lengths(np.asarray(done_T)[:, None])[0])


def write_mp4(frames_TxHxWx3: np.ndarray, path: str | pathlib.Path, fps: int = 10) -> pathlib.Path:
  path = pathlib.Path(path)
  h, w = frames_TxHxWx3.shape[1:3]
  writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
  if not writer.isOpened():
    raise RuntimeError(f"OpenCV could not open an MP4 writer for {path}")
  for frame in frames_TxHxWx3:
    writer.write(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR))
  writer.release()
  return path


def episode_frames(trace: dict, k: int, render: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
  """Frames of episode k: its initial state, then one per executed step until done."""
  n = episode_length(trace["done"][:, k])
  states = [trace["initial_state"][k]] + [trace["state"][t, k] for t in range(n)]
  return np.stack([render(np.asarray(s)) for s in states])


def write_videos(trace: dict, out_dir: pathlib.Path, render: Callable, fps: int = 10) -> list[pathlib.Path]:
  out_dir.mkdir(parents=True, exist_ok=True)
  return [write_mp4(episode_frames(trace, k, render), out_dir / f"episode_{k}.mp4", fps)
          for k in range(trace["state"].shape[1])]


def write_mcap(trace: dict, path: str | pathlib.Path, control_hz: float = 10.0) -> pathlib.Path:
  path = pathlib.Path(path)
  num_steps, num_eps = trace["state"].shape[:2]
  with open(path, "wb") as f:
    writer = Writer(f)
    writer.start(profile="", library="ejax")
    schema = writer.register_schema("ejax.Step", "jsonschema", json.dumps(STEP_SCHEMA).encode())
    for k in range(num_eps):
      channel = writer.register_channel(f"/episode_{k}", "json", schema)
      for t in range(episode_length(trace["done"][:, k])):
        msg = {"step": t, "state": trace["state"][t, k].tolist(), "action": trace["action"][t, k].tolist(),
               "reward": float(trace["reward"][t, k]), "done": bool(trace["done"][t, k])}
        stamp = int((t + 1) / control_hz * 1e9)
        writer.add_message(channel, log_time=stamp, publish_time=stamp, data=json.dumps(msg).encode())
    writer.finish()
  return path
