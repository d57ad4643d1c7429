"""The paper's bubble chart as a table and a plot: success and score of each head on PushT next to its
batch-1 latency and parameter count, from runs and a latency record made on the same card.

    python benchmarks/heads_chart.py --latency benchmarks/results/latency.json \\
        --run runs/heads/energy --run runs/heads/mse --run runs/heads/diffusion \\
        [--variant actor] [--out benchmarks/results/heads]
    python benchmarks/heads_chart.py --latency LATENCY.json --groups runs/groups/group_sweep.json

Each ``--run`` is a training run directory (``report.json`` + ``config.json``, as ``python -m ejax.train``
or ``benchmarks/pusht_sweep.py`` leave them), each ``--groups`` a ``benchmarks/group_sweep.py`` record (a
row per group x variant, seeds pooled); its head, sampler and compute dtype pick the matching row of the
latency record (``benchmarks/latency.py``) measured as ``--variant`` (default ``actor``: ``ejax.serve``);
several ``--latency`` records are joined (``merged``), as when the DP-T diffusion rows were timed apart.
Writes ``OUT.md`` (table), ``OUT.png`` (x: latency, log scale; y: score, Diffusion Policy's PushT metric,
which the paper's chart calls success; bubble area: parameters) and ``OUT.json``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import textwrap

from ejax.model import policy_net


def latency_of(what: str, want: tuple, latency_rows: list[dict], variant: str) -> dict:
  """The latency row of (head, sampler, compute dtype) measured as ``variant``; exits naming what exists."""
  key = lambda r: (r["head"], r["sampler"], r["compute_dtype"], r.get("variant", "jit"))  # noqa: E731
  match = [r for r in latency_rows if key(r) == (*want, variant)]
  if not match:
    have = sorted({key(r) for r in latency_rows})
    raise SystemExit(f"{what}: no latency row for head/sampler/dtype/variant {(*want, variant)}; "
                     f"the record has {have}")
  return {"latency_median_ms": match[0]["median_ms"], "latency_p99_ms": match[0]["p99_ms"]}


def _row(run: str, label: str, want: tuple, params: int, episodes: int, score: float, success: float,
         success_ci95, latency: dict, device, commit) -> dict:
  return {"run": run, "label": label, "head": want[0], "sampler": want[1], "compute_dtype": want[2],
          "params": params, "episodes": episodes, "score": score, "success": success,
          "success_ci95": success_ci95, **latency, "device": device, "commit": commit}


def row_for(run_dir: pathlib.Path, latency_rows: list[dict], variant: str = "actor") -> dict:
  report = json.loads((run_dir / "report.json").read_text())
  model = json.loads((run_dir / "config.json").read_text())["model"]
  want = (model["head"], policy_net.sampler_name(model), model["compute_dtype"])
  final = report["final_eval"]
  return _row(str(run_dir), run_dir.name, want, report["params"], final["episodes"], final["score"],
              final["success"]["mean"], final["success"]["ci95"],
              latency_of(str(run_dir), want, latency_rows, variant), report.get("device"),
              report.get("commit"))


def rows_for_groups(path: pathlib.Path, latency_rows: list[dict], variant: str = "actor") -> list[dict]:
  """One row per row of a ``benchmarks/group_sweep.py`` record (success and score pooled over its seeds)."""
  record = json.loads(path.read_text())
  out = []
  for g in record["rows"]:
    want = (g["head"], g["sampler"], g["compute_dtype"])
    out.append(_row(f"{path}:{g['label']}", g["label"], want, g["params"], g["episodes"] * len(g["seeds"]),
                    g["max_reward"], g["success"], g["success_pooled_ci95"],
                    latency_of(g["label"], want, latency_rows, variant), record.get("device"),
                    record.get("commit")) | {"steps": g.get("steps"), "batch_size": g.get("batch_size")})
  return out


def merged(records: list[dict]) -> dict:
  """Latency records as one: their rows in order, device / commit / command each said once, "; "-joined."""
  say = lambda key: "; ".join(dict.fromkeys(str(r.get(key)) for r in records))  # noqa: E731
  return {"rows": [row for r in records for row in r["rows"]], "device": say("device"),
          "commit": say("commit"), "command": say("command")}


def provenance(rows: list[dict], latency: dict, variant: str) -> tuple[str, str]:
  """Where the latencies and where the scores came from (card, batch, commit): the chart's caption."""
  lat = f"latency: {latency['device']}, batch 1, variant {variant}, commit {latency['commit']}"
  devices = ", ".join(dict.fromkeys(r["device"] or "device not recorded" for r in rows))
  commits = ", ".join(dict.fromkeys(r["commit"] or "not recorded" for r in rows))
  episodes = "/".join(dict.fromkeys(str(r["episodes"]) for r in rows))
  trained = "/".join(dict.fromkeys(f"{r['steps']} steps at batch {r['batch_size']}" for r in rows
                                   if r.get("steps")))
  trained = f"{trained}, " if trained else ""
  return lat, f"scores: {devices}, commit {commits}, {trained}{episodes} episodes per row"


def table(rows: list[dict], latency: dict, variant: str = "actor") -> str:
  lat, scores = provenance(rows, latency, variant)
  lines = [f"{lat[0].upper()}{lat[1:]}, `{latency['command']}`.", f"{scores[0].upper()}{scores[1:]}.", "",
           "| run | head | sampler | params | latency median / p99 (ms) | score | success (95% CI) "
           "| episodes |",
           "|---|---|---|---|---|---|---|---|"]
  for r in rows:
    lo, hi = r["success_ci95"]
    lines.append(f"| {r['label']} | {r['head']} | {r['sampler']} | {r['params'] / 1e6:.2f} M | "
                 f"{r['latency_median_ms']:.3f} / {r['latency_p99_ms']:.3f} | {r['score']:.3f} | "
                 f"{r['success']:.3f} ({lo:.3f}-{hi:.3f}) | {r['episodes']} |")
  return "\n".join(lines) + "\n"


def plot(rows: list[dict], latency: dict, path: pathlib.Path, variant: str = "actor") -> None:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import matplotlib.ticker

  fig, ax = plt.subplots(figsize=(8, 5))
  biggest = max(r["params"] for r in rows)
  for r in rows:  # one colour a row, named in the legend (labels beside close bubbles overlap)
    ax.scatter(r["latency_median_ms"], r["score"], s=1500 * r["params"] / biggest, alpha=0.5,
               label=f"{r['label']} ({r['sampler']}): {r['score']:.3f}, {r['params'] / 1e6:.1f} M")
  ax.set_xscale("log")
  lo, hi = min(r["latency_median_ms"] for r in rows) / 2, max(r["latency_median_ms"] for r in rows) * 2
  ax.set_xlim(lo, hi)
  ax.set_xticks([t for t in (0.1, 0.2, 0.3, 0.5, 1, 2, 3, 5, 10, 20, 50) if lo <= t <= hi])
  ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
  ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
  ax.set_xlabel("batch-1 latency, median (ms, log scale)")
  ax.set_ylabel("PushT score (DP's mean max coverage)")
  ax.set_ylim(0, 1)
  caption = [line for part in provenance(rows, latency, variant) for line in textwrap.wrap(part, 110)]
  ax.set_title("\n".join(["PushT: score vs latency (area: parameters)", *caption]), fontsize=7)
  legend = ax.legend(loc="lower right", fontsize=7, markerscale=0.3, title="label (sampler): score, params",
                     title_fontsize=7)
  for handle in legend.legend_handles:
    handle.set_sizes([40])
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--latency", required=True, action="append",
                 help="JSON written by benchmarks/latency.py (repeat: their rows are joined, e.g. the DP-T "
                 "diffusion rows timed in a call of their own)")
  p.add_argument("--run", action="append", default=[], help="a training run directory (repeat)")
  p.add_argument("--groups", action="append", default=[], help="a group_sweep.json (repeat): one row per "
                 "group x variant")
  p.add_argument("--out", default="benchmarks/results/heads")
  p.add_argument("--variant", default="actor", help="which latency rows (benchmarks/latency.py --variants)")
  args = p.parse_args(argv)
  latency = merged([json.loads(pathlib.Path(f).read_text()) for f in args.latency])
  if not args.run and not args.groups:
    p.error("give at least one --run or --groups")
  rows = [row_for(pathlib.Path(r), latency["rows"], args.variant) for r in args.run]
  rows += [r for g in args.groups for r in rows_for_groups(pathlib.Path(g), latency["rows"], args.variant)]
  out = pathlib.Path(args.out)
  out.parent.mkdir(parents=True, exist_ok=True)
  text = table(rows, latency, args.variant)
  out.with_suffix(".md").write_text(text)
  plot(rows, latency, out.with_suffix(".png"), args.variant)
  out.with_suffix(".json").write_text(json.dumps({"rows": rows, "latency_record": args.latency}, indent=2))
  print(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
