"""Metrics to ``metrics.jsonl`` (one JSON object per line) and TensorBoard event files in the run dir."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import tensorboardX


class MetricsLog:
  def __init__(self, workdir: str | pathlib.Path):
    self.dir = pathlib.Path(workdir)
    self.dir.mkdir(parents=True, exist_ok=True)
    self._jsonl = open(self.dir / "metrics.jsonl", "a", buffering=1)
    self._tb = tensorboardX.SummaryWriter(str(self.dir / "tb"))

  def write(self, step: int, metrics: dict, prefix: str = "train") -> None:
    flat = {f"{prefix}/{k}": float(np.asarray(v)) for k, v in metrics.items()}
    self._jsonl.write(json.dumps({"step": int(step), **flat}) + "\n")
    for k, v in flat.items():
      self._tb.add_scalar(k, v, int(step))

  def close(self) -> None:
    self._jsonl.close()
    self._tb.close()


def read_jsonl(path: str | pathlib.Path) -> list[dict]:
  with open(path) as f:
    return [json.loads(line) for line in f if line.strip()]
