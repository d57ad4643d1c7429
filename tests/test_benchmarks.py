"""Every GPU benchmark script runs on the CPU at tiny sizes and writes its JSON record (figures, card,
commit, command). Correctness only: CPU timings say nothing about the GPU's."""

import importlib.util
import json
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]


def script(name: str):
  spec = importlib.util.spec_from_file_location(f"bench_{name}", REPO / "benchmarks" / f"{name}.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def record(path: pathlib.Path) -> dict:
  out = json.loads(path.read_text())
  assert {"rows", "device", "commit", "command"} <= set(out) and out["rows"]
  return out


def test_latency_rows_per_head_and_sampler(tmp_path):
  out = tmp_path / "latency.json"
  assert script("latency").main(["--exp", "pusht:smoke", "--heads", "energy", "mse", "diffusion",
                                 "--dtypes", "float32", "--calls", "5", "--out", str(out)]) == 0
  rows = record(out)["rows"]
  assert [(r["head"], r["sampler"]) for r in rows] == [
      ("energy", "one-pass"), ("mse", "one-pass"), ("diffusion", "ddpm-100"), ("diffusion", "ddim-10")]
  assert all(r["params"] > 0 and 0 < r["median_ms"] <= r["p99_ms"] and r["calls"] == 5 for r in rows)
  assert rows[0]["chunk"] == [16, 2] and rows[0]["executable_actions"] == 8


def test_train_throughput(tmp_path, pusht_zarr):
  out = tmp_path / "train.json"
  assert script("train_throughput").main(["--exp", "pusht:smoke", "--set", f"data.path={pusht_zarr}",
                                          "--dtypes", "float32", "--calls", "2", "--out", str(out)]) == 0
  (row,) = record(out)["rows"]
  assert row["batch_size"] == 32 and row["steps_per_s"] > 0 and row["samples_per_s"] == pytest.approx(
      row["steps_per_s"] * 32)


def test_peer_and_ejax_on_the_same_episodes(tmp_path):
  """gym-pusht in 2 worker processes and ejax's evaluator, the same 3 episodes and policy."""
  out = tmp_path / "peer.json"
  assert script("peer_gym_pusht").main(["--exp", "pusht:smoke", "--episodes", "3", "--workers", "2",
                                        "--max-steps", "8", "--out", str(out)]) == 0
  (row,) = record(out)["rows"]
  assert row["episodes"] == 3 and row["workers"] == 2
  assert row["peer_wall_s"] > 0 and row["ejax_wall_s"] > 0
  assert row["speedup"] == pytest.approx(row["peer_wall_s"] / row["ejax_wall_s"])
  # the same random policy from the same states scores alike in both simulators (a loose check: the
  # policy is untrained, the episodes 8 steps)
  assert 0 <= row["peer_score"] <= 1 and abs(row["peer_score"] - row["ejax_score"]) < 0.1
