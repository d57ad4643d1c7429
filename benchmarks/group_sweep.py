"""An ablation in one GPU call: groups of models trained in one compiled graph each, all evaluated in one.

    python benchmarks/group_sweep.py --exp pusht --out DIR --seeds 0 1 --episodes 1000 --budget-s 480 \
        --base "--set a=b ..." \
        --group base "" "optim.weight_decay=1e-3,0.1" \
        --group causal "model.attention=causal" "optim.weight_decay=1e-3,0.1"

A group is one architecture (``--base`` then the group's overrides); its variants are the listed values
of ``ejax.sweep.SCALARS`` fields (one value per variant, zipped: "a=1,2 b=3,4" is two variants), each
trained once per seed, all ``vmap``ped in one graph (``ejax.sweep.train_group``). Groups train one after
another; a group is skipped when what is left of the budget is less than the slowest group so far took
(``--est-group-s`` before the first). Then every model of every trained group plays the same episodes
(Diffusion Policy's test seeds) in one graph (``ejax.sweep.evaluate_groups``). ``--reeval NAME GROUP
"OVERRIDES"`` adds GROUP's trained models once more under inference-only overrides (the diffusion head
with DDPM-100 beside its DDIM-10, say), at no training cost. ``--cache DIR`` keeps each trained group there
(``sweep.train_group``'s cache_dir) and loads it when the same command runs again: a call cut off by its
time limit, repeated on the still-warm machine, trains only the groups it had not.

Writes DIR/group_sweep.json (one row per group x variant: score = mean max reward and success, each as a
mean over seeds with a 95% t-interval across seeds and a pooled 95% interval; train seconds per group;
the evaluation's compile and run seconds; head, sampler, compute dtype and parameters per model, as
``benchmarks/heads_chart.py --groups`` reads them; device, commit, command) and prints the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import shlex
import sys
import time

import jax
import numpy as np

from ejax import config, policy, report, sweep
from ejax.model import policy_net


def parse_scalars(text: str) -> dict[str, tuple[float, ...]]:
  """"a.b=1,2 c.d=3,4" -> {"a.b": (1.0, 2.0), "c.d": (3.0, 4.0)}; fields outside ``sweep.SCALARS`` and
  lists of unequal length are refused (the message names the field and what is allowed)."""
  out = {}
  for token in shlex.split(text):
    path, sep, values = token.partition("=")
    if not sep or not values:
      raise ValueError(f"scalar {token!r}: expected FIELD=V1,V2,...")
    if path not in sweep.SCALARS:
      raise ValueError(f"scalar {path!r} cannot vary inside a group; valid: {', '.join(sweep.SCALARS)}")
    out[path] = tuple(float(v) for v in values.split(","))
  if len({len(v) for v in out.values()}) > 1:
    raise ValueError(f"every scalar needs one value per variant: {text!r}")
  return out


def reevaluated(group: sweep.Trained, name: str, overrides: list[str]) -> sweep.Trained:
  """``group``'s trained models under ``name`` with a policy built from its config plus ``overrides``;
  only inference settings may change (the parameters must still fit the network)."""
  cfg = config.apply_overrides(group.cfg, overrides)
  pol = policy.from_config(cfg, group.trainer.stats, group.trainer.info["action_dim"])
  shapes = lambda tree: jax.tree.map(lambda x: x.shape, tree)  # noqa: E731
  want = jax.eval_shape(lambda k: policy_net.init_params(pol.net, k, group.trainer.info["obs_dim"]),
                        jax.random.key(0))
  if shapes(want) != shapes(jax.tree.map(lambda x: x[0], group.params_K)):
    raise SystemExit(f"--reeval {name}: {overrides} changes the network's parameters; only inference "
                     "settings may differ")
  return dataclasses.replace(group, name=name, cfg=cfg, policy=pol)


def parse_args(argv=None) -> argparse.Namespace:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--exp", default="pusht")
  p.add_argument("--out", required=True)
  p.add_argument("--base", default="", help="overrides for every group, as --set a=b strings")
  p.add_argument("--group", nargs=3, action="append", required=True, metavar=("NAME", "OVERRIDES", "SCALARS"))
  p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
  p.add_argument("--episodes", type=int, default=1000)
  p.add_argument("--budget-s", type=float, default=480.0, help="for training; the evaluation comes after")
  p.add_argument("--est-group-s", type=float, default=120.0)
  p.add_argument("--reeval", nargs=3, action="append", default=[], metavar=("NAME", "GROUP", "OVERRIDES"),
                 help="evaluate GROUP's trained models again as NAME with inference-only overrides "
                      "(e.g. model.inference=ddpm model.inference_steps=100)")
  p.add_argument("--cache", default=None,
                 help="directory keeping every trained group (a cut-off call, run again, goes on)")
  return p.parse_args(argv)


def split_args(args: argparse.Namespace) -> tuple[list[str], list[tuple[str, list[str], dict]]]:
  """--base as a list of overrides, and each --group as (name, its overrides, its scalar variants)."""
  base = [t for t in shlex.split(args.base) if t != "--set"]
  groups = [(name, shlex.split(overrides), parse_scalars(scalars)) for name, overrides, scalars in args.group]
  return base, groups


def main(argv=None) -> int:
  started = report.git_commit()  # the commit this run started from
  args = parse_args(argv)
  out = pathlib.Path(args.out)
  out.mkdir(parents=True, exist_ok=True)
  base, groups = split_args(args)
  names = [name for name, _, _ in groups] + [name for name, _, _ in args.reeval]
  if len(set(names)) < len(names):
    raise SystemExit(f"--group names must differ: {names}")
  start, slowest, trained, skipped = time.monotonic(), args.est_group_s, [], []
  for name, overrides, scalars in groups:
    left = args.budget_s - (time.monotonic() - start)
    if left < slowest:
      skipped.append(name)
      print(f"== {name}: skipped ({left:.0f} s left, a group takes ~{slowest:.0f} s)", flush=True)
      continue
    cfg = config.apply_overrides(config.load(args.exp), base + overrides)
    g = sweep.train_group(cfg, seeds=args.seeds, scalars=scalars, name=name, cache_dir=args.cache)
    slowest = g.seconds["train_s"] if not trained else max(slowest, g.seconds["train_s"])
    trained.append(g)
    final = g.loss_CxK[-1]
    (out / "trained.json").write_text(json.dumps(  # what is done so far, should the call end early
        [{"group": t.name, "variants": t.variants, "train_s": t.seconds["train_s"],
          "cached_models": t.seconds["cached_models"], "final_loss": t.loss_CxK[-1].tolist()}
         for t in trained], indent=2))
    cached = "; from the cache" if g.seconds["cached_models"] else ""
    print(f"== {name}: {len(g.variants)} models x {g.trainer.total_steps} steps in "
          f"{g.seconds['train_s']:.0f} s (incl. compile{cached}); final loss per model "
          f"{[round(float(x), 4) for x in final]}", flush=True)
  if not trained:
    raise SystemExit("no group trained inside the budget")
  trained_by_name, overrides_of = {t.name: t for t in trained}, {n: o for n, o, _ in groups}
  for name, src, overrides in args.reeval:
    if src not in trained_by_name:
      skipped.append(name)
      continue
    extra = shlex.split(overrides)
    trained.append(reevaluated(trained_by_name[src], name, extra))
    groups.append((name, overrides_of[src] + extra, {}))
  results, _, timing = sweep.evaluate_groups(trained, args.episodes, jax.random.key(0))
  rows = sweep.table(trained, results)
  by_name = {g.name: g for g in trained}
  overrides_by_name = {n: " ".join(base + o) for n, o, _ in groups}
  # per group: the mean final training loss of each variant's seeds, keyed as sweep.table's rows are
  final_loss = {(g.name, scal): float(np.mean([loss for _, loss in members]))
                for g in trained for scal, members in sweep.by_variant(g, g.loss_CxK[-1]).items()}
  for r in rows:
    g = by_name[r["group"]]
    scal = tuple((q, r[q]) for q in g.variants[0] if q != "seed")
    r.update(overrides=overrides_by_name[g.name], steps=g.trainer.total_steps, train_s=g.seconds["train_s"],
             batch_size=g.cfg.train.batch_size, final_loss=final_loss[(g.name, scal)],
             head=g.cfg.model.head, sampler=policy_net.sampler_name(g.cfg.model),
             compute_dtype=g.cfg.model.compute_dtype,
             params=policy_net.count_params(jax.tree.map(lambda x: x[0], g.params_K)))
    r["label"] = r["group"] + "".join(f" {k.split('.')[1]}={r[k]:g}" for k in sweep.SCALARS if k in r)
  print(sweep.format_table(rows, metric="max_reward", label="label"))
  print(sweep.format_table(rows, metric="success", label="label"))
  models = sum(len(g.variants) for g in trained)
  print(f"evaluation: {models} models x {args.episodes} episodes in one graph, {timing['run_s']:.1f} s "
        f"after a {timing['compile_s']:.1f} s compile", flush=True)
  summary = {"rows": rows, "skipped": skipped, "eval": timing, "episodes": args.episodes,
             "seeds": args.seeds, "device": report.device_name(), **report.commits(started)}
  argv = sys.argv[1:] if argv is None else argv
  summary["command"] = "python benchmarks/group_sweep.py " + shlex.join(argv)
  (out / "group_sweep.json").write_text(json.dumps(summary, indent=2, default=float))
  return 0


if __name__ == "__main__":
  sys.exit(main())
