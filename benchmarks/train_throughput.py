"""Training throughput: optimizer steps/s and samples/s of the fused, jitted train step.

    python benchmarks/train_throughput.py --exp pusht --set ... [--dtypes float32 bfloat16] [--calls 20]

Times ``calls`` calls of ``steps_per_call`` fused steps after one warm-up call, device-synchronised;
writes JSON (figures, card, batch, commit, command) to --out.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax

from ejax import config, report, train


def measure(cfg, calls: int) -> dict:
  tr = train.make_trainer(cfg)
  k = train.keys(cfg)
  state = train.init_state(tr, k["init"])
  run = train.make_run_steps(tr)
  t0 = time.perf_counter()
  state, m = jax.block_until_ready(run(state, tr.train_data, k["data"], k["train"]))
  compile_s = time.perf_counter() - t0
  t0 = time.perf_counter()
  for _ in range(calls):
    state, m = run(state, tr.train_data, k["data"], k["train"])
  jax.block_until_ready(state)
  seconds = time.perf_counter() - t0
  steps = calls * cfg.train.steps_per_call
  return {"compute_dtype": cfg.model.compute_dtype, "batch_size": cfg.train.batch_size,
          "steps_per_call": cfg.train.steps_per_call, "steps_per_s": steps / seconds,
          "samples_per_s": steps * cfg.train.batch_size / seconds, "first_call_s": compile_s,
          "loss": float(m["loss"])}


def main(argv=None) -> int:
  p = argparse.ArgumentParser()
  p.add_argument("--exp", default="pusht")
  p.add_argument("--set", dest="overrides", action="append", default=[])
  p.add_argument("--dtypes", nargs="+", default=["float32", "bfloat16"])
  p.add_argument("--calls", type=int, default=20)
  p.add_argument("--out", default="benchmarks/results/train_throughput.json")
  args = p.parse_args(argv)
  rows = []
  for dtype in args.dtypes:
    cfg = config.apply_overrides(config.load(args.exp), args.overrides + [f"model.compute_dtype={dtype}"])
    rows.append(measure(cfg, args.calls))
    r = rows[-1]
    print(f"{dtype:9s} batch {r['batch_size']}: {r['steps_per_s']:.1f} steps/s, "
          f"{r['samples_per_s']:.0f} samples/s (first call {r['first_call_s']:.1f} s)", flush=True)
  report.write_benchmark(args.out, rows, "benchmarks/train_throughput.py", sys.argv[1:])
  return 0


if __name__ == "__main__":
  sys.exit(main())
