"""Train and evaluate several PushT configurations one after another (an ablation in one GPU call).

    python benchmarks/pusht_sweep.py --out DIR --budget-s 540 --base "--set a=b ..." \
        --run NAME "key=value key=value" [--run NAME2 "..."]

Each run is a full ``ejax.train.train`` (same code as the CLI) in DIR/NAME; a run is skipped when the
budget would be exceeded. Writes DIR/sweep.json with one row per run (score, success, CIs, timings).
The persistent compilation cache lets runs with identical graphs (e.g. only the optimiser differs)
skip recompiling the evaluation rollout.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys
import time

import jax

from ejax import config, report, train


def parse_args(argv=None) -> argparse.Namespace:
  p = argparse.ArgumentParser()
  p.add_argument("--exp", default="pusht")
  p.add_argument("--out", required=True)
  p.add_argument("--base", default="", help="overrides for every run, as --set a=b strings")
  p.add_argument("--run", nargs=2, action="append", metavar=("NAME", "OVERRIDES"), required=True)
  p.add_argument("--budget-s", type=float, default=540.0)
  p.add_argument("--est-run-s", type=float, default=90.0, help="skip a run if less than this is left")
  return p.parse_args(argv)


def main(argv=None) -> int:
  started = report.git_commit()  # the commit this run started from
  args = parse_args(argv)
  out = pathlib.Path(args.out)
  out.mkdir(parents=True, exist_ok=True)
  jax.config.update("jax_compilation_cache_dir", str(out / "xla_cache"))
  base = [t for t in shlex.split(args.base) if t != "--set"]
  start = time.monotonic()
  rows = []
  for name, overrides in args.run:
    if time.monotonic() - start > args.budget_s - args.est_run_s:
      rows.append({"name": name, "overrides": overrides, "skipped": "budget"})
      continue
    cfg = config.apply_overrides(config.load(args.exp), base + shlex.split(overrides))
    t0 = time.monotonic()
    train.train(cfg, out / name, progress=False)
    summary = json.loads((out / name / "report.json").read_text())
    final = summary.get("final_eval", {})
    rows.append({"name": name, "overrides": overrides, "score": final.get("score"),
                 "score_ci95": final.get("max_reward", {}).get("ci95"),
                 "success": final.get("success", {}).get("mean"),
                 "success_ci95": final.get("success", {}).get("ci95"), "episodes": final.get("episodes"),
                 "protocol_score": summary.get("protocol_score"), "history": summary.get("eval_history"),
                 "train_seconds": summary.get("train_seconds"), "wall_s": time.monotonic() - t0})
    print(f"== {name}: score {rows[-1]['score']:.3f} success {rows[-1]['success']:.3f} "
          f"(best-3 {rows[-1]['protocol_score']}) in {rows[-1]['wall_s']:.0f} s", flush=True)
    (out / "sweep.json").write_text(json.dumps({"rows": rows, "device": report.device_name(),
                                                **report.commits(started), "base": args.base}, indent=2))
  return 0


if __name__ == "__main__":
  sys.exit(main())
