"""Policy latency: one call at batch 1 (observation history -> 16-action chunk, i.e. 8 executable actions).

    python benchmarks/latency.py [--exp pusht] [--heads energy mse diffusion] [--calls 1000]
                                 [--dtypes float32 bfloat16] [--out FILE]
    python benchmarks/latency.py --exp pusht_image --heads energy   # ResNet-18 on 2 frames + policy

Median and p99 over ``calls`` device-synchronised calls after warm-up, per head and compute dtype, with the
parameter count. Random weights: latency does not depend on their values. The diffusion head is measured
with both samplers, DDPM-100 (Diffusion Policy's PushT setting) and DDIM-10, one row each (``sampler``);
the one-pass heads' rows say ``one-pass``. ``--profile DIR`` traces 20 more calls per row with
``jax.profiler`` (``ejax.profiling``): the costliest device ops, how many run per call, and the device's
busy fraction (at batch 1 a low one means the call waits on launches, not on arithmetic).
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import jax
import numpy as np

from ejax import config, evaluate, policy, profiling, report
from ejax.model import policy_net

# the diffusion head's rows: DP's PushT sampler and the fast one
DIFFUSION_SAMPLERS = (["model.inference=ddpm", "model.inference_steps=100"],
                      ["model.inference=ddim", "model.inference_steps=10"])


def measure(cfg, calls: int, profile_dir: pathlib.Path | None = None) -> dict:
  """One row: the network's call on a normalised batch-1 history (frames too for an image policy)."""
  pol, params = policy.untrained(cfg, evaluate.make_env(cfg), jax.random.key(0))
  net, action_dim = pol.net, pol.net.action_dim
  obs_dim = int(pol.stats["obs"]["scale"].shape[0])
  sample = jax.jit(policy_net.make_sampler(net, cfg.model.noise_dist), static_argnums=3)
  obs = jax.tree.map(lambda z: jax.random.uniform(jax.random.key(1), z.shape),
                     policy_net.example_obs(net, obs_dim))
  keys = jax.random.split(jax.random.key(2), calls)
  for i in range(50):
    jax.block_until_ready(sample(params, obs, keys[i], 1))
  times = np.empty(calls)
  for i in range(calls):
    t0 = time.perf_counter()
    jax.block_until_ready(sample(params, obs, keys[i], 1))
    times[i] = time.perf_counter() - t0
  sampler = "one-pass"
  if cfg.model.head == "diffusion":
    sampler = f"{cfg.model.inference}-{cfg.model.inference_steps}"
  prof = None
  if profile_dir is not None:
    prof = profiling.profile(lambda: jax.block_until_ready(sample(params, obs, keys[0], 1)), 20,
                             profile_dir / f"{cfg.model.head}-{sampler}-{cfg.model.compute_dtype}")
    print(profiling.format_top(prof), flush=True)
  return {"profile": prof, "head": cfg.model.head, "sampler": sampler,
          "compute_dtype": cfg.model.compute_dtype,
          "params": policy_net.count_params(params), "calls": calls,
          "median_ms": float(np.median(times) * 1e3), "p99_ms": float(np.quantile(times, 0.99) * 1e3),
          "chunk": [cfg.data.horizon, action_dim], "executable_actions": cfg.data.n_action_steps}


def main(argv=None) -> int:
  p = argparse.ArgumentParser()
  p.add_argument("--exp", default="pusht")
  p.add_argument("--set", dest="overrides", action="append", default=[])
  p.add_argument("--heads", nargs="+", default=["energy", "mse"], choices=policy_net.HEADS)
  p.add_argument("--dtypes", nargs="+", default=["float32", "bfloat16"])
  p.add_argument("--calls", type=int, default=1000)
  p.add_argument("--out", default="benchmarks/results/latency.json")
  p.add_argument("--profile", type=pathlib.Path, default=None, help="trace some calls into this directory")
  args = p.parse_args(argv)
  rows = []
  for head in args.heads:
    for sampler in DIFFUSION_SAMPLERS if head == "diffusion" else ([],):
      for dtype in args.dtypes:
        cfg = config.apply_overrides(config.load(args.exp), args.overrides + [
            f"model.head={head}", f"model.compute_dtype={dtype}", *sampler])
        rows.append(measure(cfg, args.calls, args.profile))
        r = rows[-1]
        print(f"{head:9s} {r['sampler']:9s} {dtype:9s} {r['params'] / 1e6:6.2f} M params: "
              f"median {r['median_ms']:.3f} ms, p99 {r['p99_ms']:.3f} ms", flush=True)
  report.write_benchmark(args.out, rows, "benchmarks/latency.py", sys.argv[1:], batch=1)
  return 0


if __name__ == "__main__":
  sys.exit(main())
