"""How a blocked call waits: ``jax.block_until_ready``, polling ``Array.is_ready()`` first, spinning first, or
not asking at all (a mailbox in pinned host memory).

    EJAX_COMMIT=<commit> python benchmarks/wait_probe.py [--calls 1000] [--gemm 4096] [--out FILE]

A blocked call whose device work is short (the floor: one elementwise op) returns ~0.04 ms after its
dispatch; one whose device work is a 0.19 ms GEMM took 0.56-0.65 ms on an H100 (``latency_parts.py``,
2026-12-25), under every CUDA scheduling flag. If the runtime's slow path is the notification that the
work finished (taken when the host starts waiting before the device is done), a host that polls
``is_ready()`` until it is true and only then blocks should take the fast path, unless ``is_ready()`` asks
for the same notification (XLA's ``GetReadyFuture`` returns at once for a completed event, and otherwise
waits on a borrowed stream and a host callback, whoever asks). ``calibrated`` asks only after spinning the
call's pipelined time (calls dispatched back to back, about the device's time). Rows: floor and GEMM, each
waited on the three ways (median, p99, mean of ``calls`` after 200 warm-up calls). Last, ``mailbox``: the
call writes its first 32 values and a counter to pinned host memory (an output in ``memory_kind=
"pinned_host"``) and the host polls the counter there, reading the values in place; its rows say how far
the values are from the blocked call's, or why the runtime refused it. The last row, ``read``: the host's
share of a mailbox call alone, ``ejax.mailbox.read`` of a box already whole in pinned host memory (its
counter found, the copy checked against its sum). ``--read-only`` times just that (no GPU needed). JAX and
``ejax.mailbox`` only (no MuJoCo), so it runs without the carried wheels.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax import mailbox as ejax_mailbox  # JAX and numpy only: no MuJoCo


def block(y):
  return jax.block_until_ready(y)


def spin(tree):
  """Poll every array's ``is_ready()`` until true, then block (by then a no-op): a wait that never sleeps.
  If ``is_ready()`` goes through the same ready future as the block (as XLA's source reads), it waits on the
  same host callback and saves only the waiting thread's wake-up."""
  for x in jax.tree.leaves(tree):
    while not x.is_ready():
      pass
  return jax.block_until_ready(tree)


def spin_for(seconds: float):
  """Spin ``seconds`` after the call returns, then block: ask only once the device should be done."""

  def wait(y):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
      pass
    return jax.block_until_ready(y)

  return wait


def pipelined(fn, x, calls: int) -> float:
  """Seconds a call with ``calls`` dispatched back to back and one block: about the device's time."""
  jax.block_until_ready(fn(x))
  t0 = time.perf_counter()
  for _ in range(calls):
    y = fn(x)
  jax.block_until_ready(y)
  return (time.perf_counter() - t0) / calls


RESULT = 32  # values a mailbox carries back (a 16 x 2 chunk's worth)


def mailbox(fn, timeout_s: float = 1.0):
  """``fn``'s first ``RESULT`` values, with a call counter after them, written to pinned host memory by the
  call itself (``ejax.mailbox``'s box); the host polls the counter in that memory and reads the values
  there, never asking the runtime whether the call is done. Returns ``call(x) -> values``."""
  dev = jax.devices()[0]

  def boxed(x, count):
    count = count + 1
    return ejax_mailbox.pack(fn(x).reshape(-1)[:RESULT], count), count

  here = jax.sharding.SingleDeviceSharding(dev)
  jitted = jax.jit(boxed, out_shardings=(ejax_mailbox.pinned_host(dev), here))
  state = {"count": jax.device_put(jnp.int32(0), dev), "n": 0, "torn": 0}

  def call(x):
    out, state["count"] = jitted(x, state["count"])
    state["n"] += 1
    values, torn = ejax_mailbox.read_counted(out, state["n"], (RESULT,), timeout_s)
    state["torn"] += torn
    return values

  call.torn = lambda: state["torn"]  # copies the check sum refused so far
  return call


def host_read(calls: int) -> dict:
  """``ejax.mailbox.read`` of a whole box (a 16 x 2 chunk, counter 5) in pinned host memory, timed alone."""
  box = jax.device_put(ejax_mailbox.pack(jnp.arange(float(RESULT)), jnp.int32(5)),
                       ejax_mailbox.pinned_host(jax.devices()[0]))
  t = timed(lambda b: ejax_mailbox.read(b, 5, (1, RESULT // 2, 2), 1.0), box, lambda r: r, calls)
  row = {"call": "whole_box", "wait": "read", "calls": calls, "median_ms": float(np.median(t) * 1e3),
         "p99_ms": float(np.quantile(t, 0.99) * 1e3), "mean_ms": float(t.mean() * 1e3)}
  print(f"whole_box  read: median {row['median_ms'] * 1e3:.1f} us, p99 {row['p99_ms'] * 1e3:.1f} us",
        flush=True)
  return row


def timed(fn, x, wait, calls: int, warmup: int = 200) -> np.ndarray:
  for _ in range(warmup):
    wait(fn(x))
  times = np.empty(calls)
  for i in range(calls):
    t0 = time.perf_counter()
    wait(fn(x))
    times[i] = time.perf_counter() - t0
  return times


def main(argv=None) -> int:
  p = argparse.ArgumentParser()
  p.add_argument("--calls", type=int, default=1000)
  p.add_argument("--gemm", type=int, default=4096)
  p.add_argument("--out", default="benchmarks/results/wait_probe.json")
  p.add_argument("--read-only", action="store_true", help="time only the host's read of a whole box")
  args = p.parse_args(argv)
  commit = os.environ.get("EJAX_COMMIT") or subprocess.run(  # a GPU call's tree has no (current) .git
      ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
  out = {"rows": [], "device": str(jax.devices()[0].device_kind), "gemm": args.gemm, "commit": commit,
         "jax": jax.__version__, "command": "python benchmarks/wait_probe.py " + " ".join(sys.argv[1:])}
  pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
  if args.read_only:
    out["rows"].append(host_read(args.calls))
    pathlib.Path(args.out).write_text(json.dumps(out, indent=2))
    return 0
  a = jax.random.normal(jax.random.key(0), (args.gemm, args.gemm), jnp.bfloat16)
  calls = {"floor": (jax.jit(lambda z: z * 2.0), jnp.ones((1, 2, 20))),
           "one_kernel": (jax.jit(lambda z: z @ z), a)}
  rows = out["rows"]
  for round_ in (1, 2):  # each set twice, alternating, against drift
    for name, (fn, x) in calls.items():
      device_s = pipelined(fn, x, args.calls)
      waits = {"block": block, "spin": spin, "calibrated": spin_for(device_s)}
      for wait in waits:
        t = timed(fn, x, waits[wait], args.calls)
        rows.append({"call": name, "wait": wait, "round": round_, "calls": args.calls,
                     "pipelined_ms": device_s * 1e3,
                     "median_ms": float(np.median(t) * 1e3), "p99_ms": float(np.quantile(t, 0.99) * 1e3),
                     "mean_ms": float(t.mean() * 1e3)})
        r = rows[-1]
        print(f"{name:10s} {wait:5s} round {round_}: median {r['median_ms']:.3f} ms, "
              f"p99 {r['p99_ms']:.3f} ms", flush=True)
  pathlib.Path(args.out).write_text(json.dumps(out, indent=2))  # written before the mailbox is tried
  for name, (fn, x) in calls.items():
    row = {"call": name, "wait": "mailbox", "calls": args.calls}
    try:
      call = mailbox(fn)
      got = call(x)
      want = np.asarray(fn(x), np.float32).reshape(-1)[:RESULT]
      row["max_abs_vs_blocked"] = float(np.abs(got - want).max())
      t = timed(call, x, lambda r: r, args.calls)
      row.update(median_ms=float(np.median(t) * 1e3), p99_ms=float(np.quantile(t, 0.99) * 1e3),
                 mean_ms=float(t.mean() * 1e3), torn_copies=call.torn())
      print(f"{name:10s} mailbox: median {row['median_ms']:.3f} ms, p99 {row['p99_ms']:.3f} ms, "
            f"max |values - blocked| {row['max_abs_vs_blocked']:.2g}, "
            f"{row['torn_copies']} torn copies refused", flush=True)
    except Exception as e:  # noqa: BLE001  (a runtime that refuses the mailbox is a result too)
      row["error"] = repr(e)[:500]
      print(f"{name:10s} mailbox: {row['error']}", flush=True)
    rows.append(row)
    pathlib.Path(args.out).write_text(json.dumps(out, indent=2))
  rows.append(host_read(args.calls))
  pathlib.Path(args.out).write_text(json.dumps(out, indent=2))
  return 0


if __name__ == "__main__":
  sys.exit(main())
