"""Where does a policy's noise-0 chunk lie among its noise-1 samples?  On the states of the demonstrations.

The reading this tests (``benchmarks/RESULTS.md``, Robomimic on absolute actions): without noise the energy
head's chunk is a compromise of a multimodal goal distribution, a goal between modes that no demonstration
took, so an absolute-goal policy fails at noise 0 where a delta policy only slows down. For each sampled
demonstration state (the observation history ending at step t, as the policy sees it in evaluation) it draws
``--samples`` chunks at noise 1 and the one chunk at noise 0, and in normalised action units over the Ta
executed steps reports

  ``ratio``    distance from the noise-0 chunk to its nearest noise-1 sample, over the median nearest-
               neighbour distance among the noise-1 samples themselves: about 1 when noise 0 lies in the
               samples' support, well above 1 when it lies off it (between modes);
  ``to_mean``  distance from the noise-0 chunk to the samples' mean, over the samples' RMS distance to it;
  ``spread``   the samples' RMS distance to their mean (how wide the policy's distribution is there);

per action group (the goal position, rotation, gripper) and overall, as medians and upper quantiles over the
states. A demonstration's own chunk is measured against the samples the same way (``demo_ratio``): that is the
yardstick for "in the support".

  python benchmarks/noise_zero_modes.py --ckpt RUN [--ckpt RUN2 ...] --hdf5 FILE --out modes.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax import policy as policy_lib
from ejax.data import normalize, obs_spec, robomimic_hdf5, sequence

# Action groups by width: robomimic's 7-D delta (pos 3, axis-angle 3, gripper 1) and the 10-D absolute goal
# (pos 3, rotation 6-D, gripper 1).
GROUPS = {7: {"position": slice(0, 3), "rotation": slice(3, 6), "gripper": slice(6, 7)},
          10: {"position": slice(0, 3), "rotation": slice(3, 9), "gripper": slice(9, 10)}}


def state_windows(ds, obs_keys, to: int, horizon: int, every: int, max_demos: int):
  """(S, To, O) observation histories and (S, H, A) the recorded chunks that start with them, at every
  ``every``-th step t of the first ``max_demos`` episodes (``ejax.data.sequence.state_windows``)."""
  win_SxH = sequence.state_windows(ds.episode_ends, horizon, to, every, max_demos)
  obs_TxO = np.asarray(obs_spec.select({k.removeprefix("obs/"): v for k, v in ds.data.items()}, obs_keys,
                                       batch_ndim=1), np.float32)
  act_TxA = np.asarray(ds.data["actions"], np.float32)  # the reader's name for the action key it read
  return obs_TxO[win_SxH[:, :to]], act_TxA[win_SxH]


def measure(pol, params, obs_SxTxO, demo_SxHxA, samples: int, key, batch: int = 256) -> dict:
  """Per state and group: the distances of the module docstring, normalised action units."""
  start, ta = pol.obs_horizon - 1, pol.n_action_steps
  zero = dataclasses.replace(pol, noise_scale=0.0)
  one = dataclasses.replace(pol, noise_scale=1.0)

  @jax.jit
  def chunks(params, obs_BxTxO, key):
    z_BxHxA = zero.sample_chunk(params, obs_BxTxO, key)[0]
    s_KxBxHxA = one.sample_chunk(params, obs_BxTxO, key, samples)
    nz = normalize.normalize(z_BxHxA, pol.stats["action"])[:, start:start + ta]
    ns = normalize.normalize(s_KxBxHxA, pol.stats["action"])[:, :, start:start + ta]
    return nz, ns

  groups = dict(GROUPS[demo_SxHxA.shape[-1]], all=slice(None))
  out = {g: {k: [] for k in ("ratio", "to_mean", "spread", "demo_ratio")} for g in groups}
  for b0 in range(0, len(obs_SxTxO), batch):
    key, sub = jax.random.split(key)
    nz_BxTxA, ns_KxBxTxA = chunks(params, jnp.asarray(obs_SxTxO[b0:b0 + batch]), sub)
    nd_BxTxA = normalize.normalize(jnp.asarray(demo_SxHxA[b0:b0 + batch]),
                                   pol.stats["action"])[:, start:start + ta]
    for g, sl in groups.items():
      z, s, d = nz_BxTxA[..., sl], ns_KxBxTxA[..., sl], nd_BxTxA[..., sl]
      flat = lambda x: x.reshape(x.shape[:-2] + (-1,))  # noqa: E731
      z, s, d = flat(z), flat(s), flat(d)                 # (B, D), (K, B, D), (B, D)
      ss_KxKxB = jnp.linalg.norm(s[:, None] - s[None, :], axis=-1)
      ss_KxKxB = ss_KxKxB + jnp.eye(samples)[:, :, None] * 1e9
      nn_B = jnp.median(ss_KxKxB.min(axis=1), axis=0)
      z_nn_B = jnp.linalg.norm(s - z[None], axis=-1).min(axis=0)
      d_nn_B = jnp.linalg.norm(s - d[None], axis=-1).min(axis=0)
      mean_BxD = s.mean(axis=0)
      spread_B = jnp.sqrt(jnp.mean(jnp.sum((s - mean_BxD[None]) ** 2, axis=-1), axis=0))
      eps = 1e-8
      out[g]["ratio"].append(np.asarray(z_nn_B / (nn_B + eps)))
      out[g]["demo_ratio"].append(np.asarray(d_nn_B / (nn_B + eps)))
      out[g]["to_mean"].append(np.asarray(jnp.linalg.norm(z - mean_BxD, axis=-1) / (spread_B + eps)))
      out[g]["spread"].append(np.asarray(spread_B))
  return {g: {k: np.concatenate(v) for k, v in d.items()} for g, d in out.items()}


def summary(per_state: dict) -> dict:
  q = lambda x: {"median": float(np.median(x)), "p90": float(np.quantile(x, 0.9)),  # noqa: E731
                 "frac_above_3": float(np.mean(x > 3.0))}
  return {g: {k: q(v) for k, v in d.items()} for g, d in per_state.items()}


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--ckpt", action="append", required=True, help="run directory (repeatable)")
  ap.add_argument("--hdf5", action="append", help="demonstrations per --ckpt (default: its config's path)")
  ap.add_argument("--samples", type=int, default=64, help="noise-1 chunks per state")
  ap.add_argument("--every", type=int, default=10, help="a state every N steps of a demonstration")
  ap.add_argument("--demos", type=int, default=50, help="first N demonstrations of the file's train mask")
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--out", type=pathlib.Path, required=True)
  args = ap.parse_args(argv)
  rows = {}
  for i, ckpt in enumerate(args.ckpt):
    pol, params, record = policy_lib.load(ckpt)
    data = record["config"]["data"]
    path = args.hdf5[i] if args.hdf5 else data["path"]
    ds = robomimic_hdf5.read(path, obs_spec.names(data["obs_keys"]), action_key=data["action_key"],
                             filter_key=data["filter_key"] or None)
    obs, demo = state_windows(ds, pol.obs_keys, pol.obs_horizon, pol.horizon, args.every, args.demos)
    t0 = time.time()
    per_state = measure(pol, params, obs, demo, args.samples, jax.random.PRNGKey(args.seed))
    rows[ckpt] = {"hdf5": path, "action_key": data["action_key"], "states": len(obs), "samples": args.samples,
                  "seconds": round(time.time() - t0, 1), "summary": summary(per_state)}
    s = rows[ckpt]["summary"]
    print(f"{ckpt} ({data['action_key']}, {len(obs)} states):", file=sys.stderr)
    for g, d in s.items():
      print(f"  {g:9s} ratio median {d['ratio']['median']:.2f} p90 {d['ratio']['p90']:.2f} "
            f">3 {d['ratio']['frac_above_3']:.2f} | demo_ratio median {d['demo_ratio']['median']:.2f} | "
            f"to_mean median {d['to_mean']['median']:.2f} | spread median {d['spread']['median']:.3f}",
            file=sys.stderr)
  args.out.write_text(json.dumps({"argv": sys.argv[1:], "runs": rows}, indent=1))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
