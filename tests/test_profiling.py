"""ejax.profiling: a trace reduced to its costliest ops (hand-made trace), and a real capture."""

import gzip
import json

import jax
import jax.numpy as jnp
import pytest

from ejax import profiling


def test_top_ops_sums_the_device_timeline_by_op(tmp_path):
  events = [
      {"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/host:CPU"}},
      {"ph": "M", "name": "process_name", "pid": 2, "args": {"name": "/device:GPU:0"}},
      {"ph": "X", "pid": 1, "tid": 1, "name": "PjitFunction(step)", "ts": 0, "dur": 900},  # host: ignored
      {"ph": "X", "pid": 2, "tid": 7, "name": "gemm", "ts": 10, "dur": 300},
      {"ph": "X", "pid": 2, "tid": 7, "name": "fusion.3", "ts": 320, "dur": 50},
      {"ph": "X", "pid": 2, "tid": 7, "name": "gemm", "ts": 400, "dur": 100},
      {"ph": "i", "pid": 2, "tid": 7, "name": "marker", "ts": 450},  # not a complete event
  ]
  path = tmp_path / "t.trace.json.gz"
  with gzip.open(path, "wt") as f:
    json.dump({"traceEvents": events}, f)
  rows, totals = profiling.top_ops(path, k=5)
  assert [(r["name"], r["total_us"], r["count"]) for r in rows] == [("gemm", 400.0, 2), ("fusion.3", 50.0, 1)]
  assert rows[0]["share"] == pytest.approx(400 / 450) and rows[0]["process"] == "/device:GPU:0"
  assert totals == {"timeline": "device", "total_us": 450.0, "count": 3, "span_us": 490.0,
                    "by_kind": {"matmul": pytest.approx(400 / 450), "elementwise": pytest.approx(50 / 450)},
                    "gaps": [10.0, 30.0]}  # 310 -> 320 and 370 -> 400
  rows, totals = profiling.top_ops(path, k=1)
  assert len(rows) == 1 and totals["total_us"] == 450.0  # the total counts every op, not just the top k


def test_idle_gaps_are_where_nothing_runs_and_split_short_from_long():
  ev = lambda ts, dur: {"ts": ts, "dur": dur}  # noqa: E731
  # out of order; the second overlaps the first (another stream): no gap between them
  events = [ev(100, 5), ev(0, 50), ev(40, 20), ev(62, 3), ev(300, 1)]
  assert profiling.idle_gaps(events) == [2.0, 35.0, 195.0]
  assert profiling.idle_gaps([]) == [] and profiling.idle_gaps([ev(0, 1)]) == []
  summary = profiling.idle_summary([2.0, 35.0, 195.0, 4.0], calls=2)
  assert summary == {"gap_us": profiling.GAP_US, "short_per_call": 1.0, "short_us_per_call": 3.0,
                     "long_per_call": 1.0, "long_us_per_call": 115.0, "median_short_us": 4.0}


def test_profile_captures_a_trace_of_the_calls(tmp_path):
  f = jax.jit(lambda x: jnp.tanh(x @ x).sum())
  x = jnp.ones((64, 64))
  f(x).block_until_ready()
  prof = profiling.profile(lambda: f(x).block_until_ready(), 3, tmp_path / "prof")
  assert prof["trace"].endswith(".trace.json.gz") and prof["top"] and prof["wall_us_per_call"] > 0
  assert prof["timeline"] in ("host", "device") and prof["op_us_per_call"] > 0
  assert profiling.format_top(prof).count("\n") == min(len(prof["top"]), 10) + 2
  assert prof["idle"]["gap_us"] == profiling.GAP_US and prof["idle"]["short_us_per_call"] >= 0
  assert "idle per call: " in profiling.format_top(prof)
  assert sum(prof["by_kind"].values()) == pytest.approx(1.0)
  with pytest.raises(FileNotFoundError, match="no \\*.trace.json.gz"):
    profiling.trace_file(tmp_path / "empty")


def test_kernel_kinds_from_xla_gpu_names():
  names = {"nvjet_sm90_tst_128x128_64x6_2x1_v_bz_TNT": "matmul", "gemm_fusion_dot_7": "matmul",
           "triton_softmax_30": "softmax", "input_reduce_fusion_20": "reduce", "memcpy32_post": "copy",
           "input_transpose_fusion_67": "copy", "loop_convert_fusion_15": "convert",
           "loop_multiply_fusion_11": "elementwise", "wrapped_convert_5": "convert",
           "rng_bit_generator": "other"}
  assert {n: profiling.kind_of(n) for n in names} == names
