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
  # forward + backward touch every dense weight at least 3 times per sample, 2 FLOPs each (multiply, add)
  params = row["params"]
  assert 6 * params * 32 < row["flops_per_step"] < 200 * 6 * params * 32
  assert row["achieved_tflops"] == pytest.approx(row["flops_per_step"] * row["steps_per_s"] / 1e12)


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


def test_heads_chart_joins_runs_with_their_latency_rows(tmp_path):
  import cv2
  lat_rows = [{"head": h, "sampler": s, "compute_dtype": "float32", "median_ms": m, "p99_ms": 2 * m}
              for h, s, m in (("energy", "one-pass", 0.2), ("diffusion", "ddpm-100", 9.0),
                              ("diffusion", "ddim-10", 1.1))]
  latency = tmp_path / "latency.json"
  latency.write_text(json.dumps({"rows": lat_rows, "device": "cpu", "commit": "abc", "command": "x"}))
  runs = []
  for name, model, success in (("e", {"head": "energy"}, 0.7),
                               ("d", {"head": "diffusion", "inference": "ddim", "inference_steps": 10}, 0.6)):
    run = tmp_path / name
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"model": {**model, "compute_dtype": "float32"}}))
    (run / "report.json").write_text(json.dumps({"params": 1000, "final_eval": {
        "episodes": 1000, "score": success + 0.1, "success": {"mean": success, "ci95": [success - 0.03,
                                                                                        success + 0.03]}}}))
    runs += ["--run", str(run)]
  chart = script("heads_chart")
  assert chart.main(["--latency", str(latency), *runs, "--out", str(tmp_path / "heads")]) == 0
  rows = json.loads((tmp_path / "heads.json").read_text())["rows"]
  assert [(r["head"], r["sampler"], r["latency_median_ms"]) for r in rows] == [
      ("energy", "one-pass", 0.2), ("diffusion", "ddim-10", 1.1)]
  assert "| diffusion | ddim-10 | 0.00 M | 1.100 / 2.200 | 0.600 (0.570-0.630) | 0.700 | 1000 |" in (
      tmp_path / "heads.md").read_text()
  assert cv2.imread(str(tmp_path / "heads.png")) is not None
  mse = {"model": {"head": "mse", "compute_dtype": "float32"}}
  (tmp_path / "e" / "config.json").write_text(json.dumps(mse))
  with pytest.raises(SystemExit, match="no latency row for head/sampler/dtype"):
    chart.main(["--latency", str(latency), *runs, "--out", str(tmp_path / "heads2")])


def test_group_sweep_trains_variants_in_one_graph_and_evaluates_them(tmp_path, pusht_zarr):
  gs = script("group_sweep")
  assert gs.parse_scalars("optim.lr=1e-4,3e-4 loss.alpha=1,2") == {"optim.lr": (1e-4, 3e-4),
                                                                  "loss.alpha": (1.0, 2.0)}
  with pytest.raises(ValueError, match="model.width.*cannot vary"):
    gs.parse_scalars("model.width=64,128")
  with pytest.raises(ValueError, match="one value per variant"):
    gs.parse_scalars("optim.lr=1e-4,3e-4 loss.alpha=1")
  with pytest.raises(SystemExit, match="no group trained"):
    gs.main(["--exp", "pusht:smoke", "--out", str(tmp_path), "--budget-s", "0", "--group", "a", "", ""])
  gs.main(["--exp", "pusht:smoke", "--out", str(tmp_path), "--seeds", "0", "--episodes", "2",
           "--base", f"--set data.path={pusht_zarr} --set train.num_steps=10", "--budget-s", "600",
           "--group", "base", "", "optim.lr=1e-4,3e-3"])
  out = record(tmp_path / "group_sweep.json")
  assert [r["label"] for r in out["rows"]] == ["base lr=0.0001", "base lr=0.003"]
  assert all(r["episodes"] == 2 and r["steps"] == 10 and 0 <= r["max_reward"] <= 1 for r in out["rows"])
  assert out["rows"][0]["final_loss"] != out["rows"][1]["final_loss"]  # the learning rate was used
