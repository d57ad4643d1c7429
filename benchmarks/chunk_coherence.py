"""Do a chunk's steps commit to one mode? The bimodal probe (experiments/bimodal.py) trained three ways:

- ``per_step``: the paper's noise, one draw per (sample, step), energy score per step;
- ``shared``: one draw per chunk (``model.noise_per_step=False``), energy score per step;
- ``chunk``: one draw per chunk and the energy score over the whole chunk (``loss.score_over=chunk``).

For each, 2,000 sampled chunks: the fraction whose every step lies nearest the same mode (independent
per-step draws give p^H + (1-p)^H, 0.25 for the probe's p = 0.3, H = 4), the first step's share of mode 0
(the data: p) and the fraction of steps within 0.1 of a mode.

    python benchmarks/chunk_coherence.py [--steps 600] [--out benchmarks/results/chunk_coherence.json]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile

import jax

from ejax import config, probe, report, toy_data, train

VARIANTS = {
    "per_step": [],
    "shared": ["model.noise_per_step=False"],
    "chunk": ["model.noise_per_step=False", "loss.score_over=chunk"],
}


def measure(name: str, steps: int, num_chunks: int, workdir: pathlib.Path) -> dict:
  cfg = config.apply_overrides(config.load("bimodal"), VARIANTS[name] + [f"train.num_steps={steps}"])
  tr, state = train.train(cfg, workdir / name, progress=False)
  chunks_NxHx2 = probe.toy_chunks(tr, cfg, train.eval_params(cfg, state), num_chunks, jax.random.key(7))
  mode_NxH, dist_NxH = toy_data.classify_steps(chunks_NxHx2)
  p, h = cfg.data.mode_prob, cfg.data.horizon
  return {"variant": name, "overrides": VARIANTS[name], "train_steps": steps,
          "batch_size": cfg.train.batch_size, "chunks": num_chunks,
          "single_mode": toy_data.single_mode_fraction(mode_NxH),
          "independent_steps_would_give": p ** h + (1 - p) ** h,
          "first_step_mode0": float((mode_NxH[:, 0] == 0).mean()), "data_mode0": p,
          "steps_on_a_mode": float((dist_NxH < 0.1).mean())}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--steps", type=int, default=600)
  p.add_argument("--chunks", type=int, default=2000)
  p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
  p.add_argument("--out", default="benchmarks/results/chunk_coherence.json")
  started = report.git_commit()  # the commit this run started from
  args = p.parse_args(argv)
  rows = []
  with tempfile.TemporaryDirectory() as tmp:
    for name in args.variants:
      rows.append(measure(name, args.steps, args.chunks, pathlib.Path(tmp)))
      r = rows[-1]
      print(f"{name:9s} single-mode chunks {r['single_mode']:.3f} (independent steps: "
            f"{r['independent_steps_would_give']:.3f}), first step on mode 0 {r['first_step_mode0']:.3f} "
            f"(data {r['data_mode0']:.2f}), steps on a mode {r['steps_on_a_mode']:.3f}", flush=True)
  argv = sys.argv[1:] if argv is None else argv
  report.write_benchmark(args.out, rows, "benchmarks/chunk_coherence.py", argv, commit=started)
  return 0


if __name__ == "__main__":
  sys.exit(main())
