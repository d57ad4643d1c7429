"""Training throughput: optimizer steps/s and samples/s of the fused, jitted train step.

    python benchmarks/train_throughput.py --exp pusht --set ... [--dtypes float32 bfloat16] [--calls 20]

Times ``calls`` calls of ``steps_per_call`` fused steps after one warm-up call, device-synchronised;
writes JSON (figures, card, batch, commit, command) to --out. Each row also carries XLA's FLOP count of
one optimizer step (``flops_per_step``, from the lowered step's cost analysis: matmuls and elementwise,
forward and backward) and the rate it implies (``achieved_tflops``): set against the card's peak, it says
whether the step is compute-bound or waits on something else (launches, memory, the data gather).
``kernels`` is the compiled module's census (``profiling.kernel_census``: its fusions, how many of them
transpose, its custom calls), read from the text without a profile, so a layout change shows in any row.
``--profile DIR`` then traces a few more calls with ``jax.profiler`` (``ejax.profiling``): the row gets the
costliest device ops, the device's busy fraction and the device time per model scope (``by_scope``: "the
head's backward pass, 30%"), and DIR/<dtype>/ keeps the trace and the compiled step's HLO text (gzip'd).
"""

from __future__ import annotations

import argparse
import gzip
import os
import pathlib
import sys
import time

import jax

from ejax import config, profiling, report, train
from ejax.model import policy_net


def step_flops(tr, state, k) -> float | None:
  """XLA's FLOP estimate of one train step (None where the backend gives none)."""
  batch = train.batch_for_step(tr, tr.train_data, k["data"], state.step)
  cost = jax.jit(train.make_train_step(tr)).lower(state, batch, k["train"]).cost_analysis()
  if isinstance(cost, (list, tuple)):
    cost = cost[0] if cost else {}
  flops = float((cost or {}).get("flops", 0.0))
  return flops if flops > 0 else None


def measure(cfg, calls: int, profile_dir: pathlib.Path | None = None) -> dict:
  tr = train.make_trainer(cfg)
  k = train.keys(cfg)
  state = train.init_state(tr, k["init"])
  flops = step_flops(tr, state, k)
  t0 = time.perf_counter()
  # compiled ahead of time so that the profile can name the model part of each kernel from the module's text
  run = train.make_run_steps(tr).lower(state, tr.train_data, k["data"], k["train"]).compile()
  state, m = jax.block_until_ready(run(state, tr.train_data, k["data"], k["train"]))
  compile_s = time.perf_counter() - t0
  hlo = run.as_text()
  kernels = profiling.kernel_census(hlo)  # what one step launches, from the compiled text
  t0 = time.perf_counter()
  for _ in range(calls):
    state, m = run(state, tr.train_data, k["data"], k["train"])
  jax.block_until_ready(state)
  seconds = time.perf_counter() - t0
  steps = calls * cfg.train.steps_per_call
  prof = None
  if profile_dir is not None:
    def one_call():
      nonlocal state
      state, _ = jax.block_until_ready(run(state, tr.train_data, k["data"], k["train"]))
    # the 60 costliest kernels (not 15): the step is ~1,400 kernels and the trace itself stays on the device
    prof_dir = profile_dir / cfg.model.compute_dtype
    prof = profiling.profile(one_call, 3, prof_dir, k=60, hlo_text=hlo)
    with gzip.open(prof_dir / "train_step.hlo.txt.gz", "wt") as f:  # small, and packed back with the JSON
      f.write(hlo)
    print(profiling.format_top(prof), flush=True)
  return {"profile": prof, "compute_dtype": cfg.model.compute_dtype, "batch_size": cfg.train.batch_size,
          "steps_per_call": cfg.train.steps_per_call, "scan_unroll": train.scan_unroll(cfg.train),
          "xla_flags": os.environ.get("XLA_FLAGS", ""), "steps_per_s": steps / seconds,
          "samples_per_s": steps * cfg.train.batch_size / seconds, "first_call_s": compile_s,
          "loss": float(m["loss"]), "params": policy_net.count_params(state.params), "flops_per_step": flops,
          "achieved_tflops": flops * steps / seconds / 1e12 if flops else None, "kernels": kernels}


def parse_args(argv=None) -> argparse.Namespace:
  p = argparse.ArgumentParser()
  p.add_argument("--exp", default="pusht")
  p.add_argument("--set", dest="overrides", action="append", default=[])
  p.add_argument("--dtypes", nargs="+", default=["float32", "bfloat16"])
  p.add_argument("--calls", type=int, default=20)
  p.add_argument("--out", default="benchmarks/results/train_throughput.json")
  p.add_argument("--profile", type=pathlib.Path, default=None, help="trace a few calls into this directory")
  return p.parse_args(argv)


def main(argv=None) -> int:
  started = report.git_commit()  # the commit this run started from
  args = parse_args(argv)
  rows = []
  for dtype in args.dtypes:
    cfg = config.apply_overrides(config.load(args.exp), args.overrides + [f"model.compute_dtype={dtype}"])
    rows.append(measure(cfg, args.calls, args.profile))
    r = rows[-1]
    kn = r["kernels"]
    print(f"{dtype:9s} batch {r['batch_size']}: {r['steps_per_s']:.1f} steps/s, "
          f"{r['samples_per_s']:.0f} samples/s (first call {r['first_call_s']:.1f} s); compiled step: "
          f"{kn['fusions']} fusions ({kn['transpose_fusions']} transposing), "
          f"{kn['custom_calls']} custom calls", flush=True)
  report.write_benchmark(args.out, rows, "benchmarks/train_throughput.py", sys.argv[1:], commit=started)
  return 0


if __name__ == "__main__":
  sys.exit(main())
